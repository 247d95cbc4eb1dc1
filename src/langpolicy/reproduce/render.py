"""A table's results file (tableN.json) -> tableN.md (ours over seeds beside the paper) and
tableN.png."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

from langpolicy.reproduce.rows import FEATURE_COLUMNS
from langpolicy.reproduce.spread import PAIR_COLUMNS, SPREAD_COLUMNS

_HEADERS: Final[dict[str, str]] = {
    "Dtc": "Dtc pick/pour",
    "MAE": "MAE pick/pour (rad)",
    "Dst": "Dst pick/pour (cm)",
}
_KEYS: Final[dict[str, str]] = {"Pick": "pick", "Pour": "pour", "Seq": "seq", "QDif": "qdif"}


def row_values(m: dict[str, Any]) -> dict[str, Any]:
    """The table's numbers from one metrics.json: rates {"rate", "ci95", "n"}, pick/pour
    pairs, PIn (mean share in the bowl), pour success per feature set {"rate", "n"}."""
    values: dict[str, Any] = {
        col: {k: m[key][k] for k in ("rate", "ci95", "n")} for col, key in _KEYS.items()
    }
    values["Dtc"] = {k: m["dtc"][k] for k in ("pick", "pour")}
    values["MAE"] = {k: m["mae"][k] for k in ("pick", "pour")}
    values["Dst"] = {k: m["dst"][k] for k in ("pick", "pour")}
    values["PIn"] = m["pin"]["mean"]
    for col in FEATURE_COLUMNS:
        f = m["by_features"]["none" if col == "None" else col]
        values[col] = {"rate": f["rate"], "n": f["n"]}
    return values


def _num(value: float | None, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _ours(col: str, v: Any) -> str:
    """One summary cell (spread.over_seeds): "mean ± sd" (a single seed: its figure)."""
    if v is None:
        return "–"
    digits = 1 if col == "Dst" else 2
    if col in SPREAD_COLUMNS:
        sd = "" if v["sd"] is None else f" ± {v['sd']:.2f}"
        return f"{_num(v['mean'])}{sd}"
    if col in PAIR_COLUMNS:
        return f"{_num(v['pick'], digits)}/{_num(v['pour'], digits)}"
    if col in FEATURE_COLUMNS:
        return "–" if v["rate"] is None else f"{_num(v['rate'])} (n {v['n']})"
    return _num(v)


def cell(col: str, ours: Any, paper: float | None) -> str:
    """ "ours · paper" (either may be missing: "–")."""
    theirs = "–" if paper is None else _num(paper, 1 if col == "Dst" else 2)
    return f"{_ours(col, ours)} · {theirs}"


def seeds_done(row: dict[str, Any]) -> str:
    """ "2 of 3 seeds", "pending (0 of 3 seeds)", or for a shipped row "shipped file"."""
    seeds = row.get("seeds") or []
    done = sum(1 for s in seeds if s.get("status") == "done")
    if row.get("shipped"):
        return "shipped file" if done else "pending (shipped file)"
    text = f"{done} of {len(seeds)} seeds"
    return text if done else f"pending ({text})"


def format_results(results: dict[str, Any]) -> str:
    """The Markdown of one table: a row per entry, each cell "mean ± sd over the training
    seeds · the paper's", then every seed's own figures."""
    columns: list[str] = list(results["columns"])
    header = ["#", "Row", *(_HEADERS.get(c, c) for c in columns), "seeds", "n", "train"]
    lines = [
        f"# {results['title']}",
        "",
        f"Scale **{results['scale']['name']}**, beside {results['paper_label']}. Each cell: "
        "**ours, mean ± standard deviation over the training seeds · the paper's**; a row "
        "with no finished seed is pending (no figure).",
        "",
        *_provenance(results),
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---:", "---", *(["---:"] * (len(header) - 2))]) + "|",
    ]
    for i, row in enumerate(results["rows"], 1):
        done = [s for s in row.get("seeds") or [] if s.get("status") == "done"]
        values = (row.get("values") or {}) if done else {}
        paper = row.get("paper") or {}
        cells = [cell(c, values.get(c), paper.get(c)) for c in columns]
        n = "–" if not done else str(done[0]["n"])
        lines.append(
            "| " + " | ".join([str(i), row["label"], *cells, seeds_done(row), n, _train(row)])
            + " |"
        )  # fmt: skip
    lines += ["", *_per_seed(results), "", *_notes(results)]
    return "\n".join(lines) + "\n"


def _provenance(results: dict[str, Any]) -> list[str]:
    p = results.get("provenance") or {}
    return [
        f"* Command (rerun it to resume; nothing finished is redone): `{results.get('command')}`",
        f"* Written {p.get('date', '–')} on {p.get('cpu', '–')} ({p.get('cpu_count', '–')} "
        "cores, shared with other work: wall times are not comparable, the figures are).",
    ]


def _per_seed(results: dict[str, Any]) -> list[str]:
    lines = [
        "## Per seed",
        "",
        "| # | Row | seed | Pick | Pour | Seq | n | run |",
        "|---:|---|---:|---:|---:|---:|---:|---|",
    ]
    for i, row in enumerate(results["rows"], 1):
        for s in row.get("seeds") or []:
            if s.get("status") != "done":
                continue
            v = s["values"]
            rates = [_num(v[c]["rate"]) for c in ("Pick", "Pour", "Seq")]
            seed = "shipped" if row.get("shipped") else str(s["seed"])
            lines.append(
                f"| {i} | {row['label']} | {seed} | " + " | ".join(rates)
                + f" | {s['n']} | {s.get('run', '–')} |"
            )  # fmt: skip
    if len(lines) == 4:
        lines.append("| – | no seed finished yet | | | | | | |")
    return lines


def _train(row: dict[str, Any]) -> str:
    if row.get("shipped"):
        return "the shipped policy"
    done = [s["train"] for s in row.get("seeds") or [] if s.get("status") == "done"]
    if not done:
        return "pending"
    return f"{done[0]['step']} steps, {done[0]['samples']} samples"


def _notes(results: dict[str, Any]) -> list[str]:
    b, s, e = results["budget"], results["scale"], results["evaluation"]
    budget = (
        f"{b['steps']} steps (no wall-clock limit), batch {b['batch_size']}, lr {b['lr']:g} "
        f"(cosine), training seeds {', '.join(str(x) for x in b['seeds'])}, the same for every row"
    )
    given = results.get("data")
    source = (
        f"given datasets {', '.join(given['train'])} (training"
        + (f", {given['train_episodes']} episodes" if "train_episodes" in given else "")
        + f") and "
        f"{', '.join(given['val'])} (validation)"
        if given
        else f"scale {s['name']!r}, {s['episodes']} training demonstrations "
        f"({2 * s['episodes']} samples), {s['val_episodes']} validation"
    )
    detector = results.get("detector")
    notes = [
        f"* Training per row and seed: {budget}. A run is cached under DIR/runs/<hash of its "
        "config, seed and data>, so rows that train the same model share it.",
        f"* Data: {source}; the dataset-size rows take the first N episodes, N = the "
        "paper's share of its 20,000 demonstrations applied to ours (exact at 20,000).",
        *([f"* Detector: {detector}."] if detector else []),
        f"* Evaluation: {e['episodes']} episodes per row and seed on test seeds from "
        f"{e['seed']} (the same for every row), seeds whose expert fails skipped; perception "
        "as the row says (default: the detector). GT: the policy is fed the demonstration's "
        "states; CL: closed loop.",
        "* Rates in [0, 1]; Dtc: the share of grasps / pours nearest "
        "the commanded object; PIn: the share of poured particles in the commanded bowl; "
        "QDif: the poured quantity matches the command; MAE: joint error (rad) against the "
        "expert's demonstration; Dst: tool distance to the target (cm); feature columns: "
        "pour success by the features that single out the bowl (mean over seeds). The paper "
        "gives one Dtc, MAE and Dst per row; ours are pick/pour (means over seeds).",
    ]
    return notes + [f"* {n}" for n in results.get("notes", [])]


def plot_seq(results: dict[str, Any], path: str | Path) -> None:
    """Bar chart of seq success per row (mean over seeds, ± sd whiskers, each seed a dot),
    the paper's figure as a tick."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results["rows"]
    xs = list(range(len(rows)))
    fig, ax = plt.subplots(figsize=(max(5.0, 0.7 * len(rows) + 2), 4.0))
    for x, r in zip(xs, rows, strict=True):
        seeds = [s["values"]["Seq"]["rate"] for s in r.get("seeds") or []
                 if s.get("status") == "done"]  # fmt: skip
        if not seeds:
            ax.text(x, 0.02, "pending", rotation=90, ha="center", va="bottom", fontsize=8)
            continue
        summary = (r.get("values") or {}).get("Seq") or {}
        ax.bar([x], [summary.get("mean", 0.0)], color="#4c72b0")
        if summary.get("sd") is not None:
            ax.errorbar([x], [summary["mean"]], yerr=[summary["sd"]], fmt="none",
                        ecolor="black", capsize=3)  # fmt: skip
        ax.scatter([x] * len(seeds), seeds, s=12, color="black", zorder=3)
    paper = [(x, (r.get("paper") or {}).get("Seq")) for x, r in zip(xs, rows, strict=True)]
    px = [x for x, p in paper if p is not None]
    ax.scatter(px, [p for _, p in paper if p is not None], marker="_", s=400, color="#dd8452",
               linewidths=3, label="paper", zorder=3)  # fmt: skip
    ax.set_xticks(xs, [r["label"] for r in rows], rotation=35, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("seq success (bar: mean, whisker: sd, dots: seeds)")
    ax.set_title(results["title"], fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
