"""A table's results file (tableN.json) -> tableN.md (ours beside the paper) and tableN.png."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

from langpolicy.reproduce.rows import FEATURE_COLUMNS

RATE_COLUMNS: Final[tuple[str, ...]] = ("Pick", "Pour", "Seq", "QDif")
"""Rates with a Wilson 95% CI."""
PAIR_COLUMNS: Final[tuple[str, ...]] = ("Dtc", "MAE", "Dst")
"""Ours pick/pour; the paper's one figure."""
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
    if v is None:
        return "–"
    digits = 1 if col == "Dst" else 2
    if col in RATE_COLUMNS:
        lo, hi = v["ci95"]
        return f"{_num(v['rate'])} [{lo:.2f}, {hi:.2f}]"
    if col in PAIR_COLUMNS:
        return f"{_num(v['pick'], digits)}/{_num(v['pour'], digits)}"
    if col in FEATURE_COLUMNS:
        return "–" if v["rate"] is None else f"{_num(v['rate'])} (n {v['n']})"
    return _num(v)


def cell(col: str, ours: Any, paper: float | None) -> str:
    """ "ours · paper" (either may be missing: "–")."""
    theirs = "–" if paper is None else _num(paper, 1 if col == "Dst" else 2)
    return f"{_ours(col, ours)} · {theirs}"


def format_results(results: dict[str, Any]) -> str:
    """The Markdown of one table: a row per entry, each cell "ours [95% CI] · paper"."""
    columns: list[str] = list(results["columns"])
    header = ["#", "Row", *(_HEADERS.get(c, c) for c in columns), "n", "train"]
    lines = [
        f"# {results['title']}",
        "",
        f"`langpolicy reproduce {results['table']} --scale {results['scale']['name']}` "
        f"(beside {results['paper_label']}). Each cell: **ours [95% CI] · the paper's**.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---:", "---", *(["---:"] * (len(header) - 2))]) + "|",
    ]
    for i, row in enumerate(results["rows"], 1):
        values = row.get("values") or {}
        paper = row.get("paper") or {}
        cells = [cell(c, values.get(c), paper.get(c)) for c in columns]
        n = "–" if row.get("n") is None else str(row["n"])
        lines.append("| " + " | ".join([str(i), row["label"], *cells, n, _train(row)]) + " |")
    lines += ["", *_notes(results)]
    return "\n".join(lines) + "\n"


def _train(row: dict[str, Any]) -> str:
    t = row.get("train")
    if row.get("status") != "done" or not t:
        return str(row.get("status", "pending"))
    by = "" if t.get("stopped_by") == "steps" else " (budget)"
    return f"{t['step']} steps, {t['samples']} samples, {t['used_s'] / 60:.0f} min{by}"


def _notes(results: dict[str, Any]) -> list[str]:
    b, s, e = results["budget"], results["scale"], results["evaluation"]
    budget = (
        f"{b['steps']} steps" + (f" or {b['minutes']:g} min" if b["minutes"] else "")
        + f", batch {b['batch_size']}, lr {b['lr']:g} (cosine), the same for every row"
    )  # fmt: skip
    given = results.get("data")
    source = (
        f"given datasets {', '.join(given['train'])} (training) and "
        f"{', '.join(given['val'])} (validation)"
        if given
        else f"scale {s['name']!r}, {s['episodes']} training demonstrations "
        f"({2 * s['episodes']} samples), {s['val_episodes']} validation"
    )
    detector = results.get("detector")
    notes = [
        f"* Training budget per row: {budget}; rows stopped by the wall-clock budget say "
        "so in the last column. A row's run is cached under DIR/runs/<hash of its config "
        "and data>, so rows that train the same model share it.",
        f"* Data: {source}; the dataset-size rows take the first N episodes, N = the "
        "paper's share of its 20,000 demonstrations applied to ours (exact at 20,000).",
        *([f"* Detector: {detector}."] if detector else []),
        f"* Evaluation: {e['episodes']} episodes per row on test seeds from {e['seed']} "
        "(the same for every row), seeds whose expert fails skipped; perception as the row "
        "says (default: the detector). GT: the policy is fed the demonstration's states; "
        "CL: closed loop.",
        "* Rates in [0, 1] with Wilson 95% CIs; Dtc: the share of grasps / pours nearest "
        "the commanded object; PIn: the share of poured particles in the commanded bowl; "
        "QDif: the poured quantity matches the command; MAE: joint error (rad) against the "
        "expert's demonstration; Dst: tool distance to the target (cm); feature columns: "
        "pour success by the features that single out the bowl. The paper gives one Dtc, "
        "MAE and Dst per row; ours are pick/pour.",
    ]
    return notes + [f"* {n}" for n in results.get("notes", [])]


def plot_seq(results: dict[str, Any], path: str | Path) -> None:
    """Bar chart of seq success per row (95% CI whiskers), the paper's figure as a tick."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results["rows"]
    labels = [r["label"] for r in rows]
    ours = [((r.get("values") or {}).get("Seq") or {}) for r in rows]
    xs = list(range(len(rows)))
    fig, ax = plt.subplots(figsize=(max(5.0, 0.7 * len(rows) + 2), 4.0))
    done = [(x, o) for x, o in zip(xs, ours, strict=True) if o]
    if done:
        dx, rate = [x for x, _ in done], [o["rate"] for _, o in done]
        err = [
            [o["rate"] - o["ci95"][0] for _, o in done],
            [o["ci95"][1] - o["rate"] for _, o in done],
        ]
        ax.bar(dx, rate, color="#4c72b0", label="ours")
        ax.errorbar(dx, rate, yerr=err, fmt="none", ecolor="black", capsize=3, label="95% CI")
    paper = [(x, (r.get("paper") or {}).get("Seq")) for x, r in zip(xs, rows, strict=True)]
    px = [x for x, p in paper if p is not None]
    ax.scatter(px, [p for _, p in paper if p is not None], marker="_", s=400, color="#dd8452",
               linewidths=3, label="paper", zorder=3)  # fmt: skip
    for x, o in zip(xs, ours, strict=True):
        if not o:
            ax.text(x, 0.02, "pending", rotation=90, ha="center", va="bottom", fontsize=8)
    ax.set_xticks(xs, labels, rotation=35, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("seq success")
    ax.set_title(results["title"], fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
