"""`langpolicy reproduce --scale S`: the whole pipeline into DIR, and its table.md."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.reproduce.scale import EVAL_SEED, SCALES, ReproduceScale, check_scale
from langpolicy.reproduce.stages import (
    Stages,
    log_line,
    stage_data,
    stage_detector,
    stage_evaluate,
    stage_policy,
    wall,
)

TABLE_COLUMNS: Final[tuple[str, ...]] = (
    "Pick", "Pour", "Seq", "pour_given_pick", "Dtc pick/pour", "PIn", "QDif", "MAE pick/pour",
)  # fmt: skip
"""Table 1's columns (Dtc and MAE in rad, pick/pour)."""


@dataclass(frozen=True)
class ReproduceResult:
    """Where the run's outputs are, and what each stage did ("done" or "skipped")."""

    out: Path
    scale: ReproduceScale
    stages: dict[str, str]
    table: dict[str, Any]
    table_md: str


# --- the table ------------------------------------------------------------------------------
def table_row(m: dict[str, Any]) -> dict[str, Any]:
    """Table 1's numbers from one metrics.json (rates in [0, 1], Dtc and MAE pick/pour)."""
    return {
        "n": m["n"],
        "Pick": m["pick"]["rate"],
        "Pour": m["pour"]["rate"],
        "Seq": m["seq"]["rate"],
        "pour_given_pick": m["pour_given_pick"]["rate"],
        "Dtc": {"pick": m["dtc"]["pick"], "pour": m["dtc"]["pour"]},
        "PIn": m["pin"]["mean"],
        "QDif": m["qdif"]["rate"],
        "MAE": {"pick": m["mae"]["pick"], "pour": m["mae"]["pour"]},
    }


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def format_table(table: dict[str, Any]) -> str:
    """The Markdown table: one row per condition, Table 1's columns."""
    header = ["Condition", *TABLE_COLUMNS, "n"]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---", *(["---:"] * (len(header) - 1))]) + "|",
    ]
    for condition, r in table["rows"].items():
        cells = [
            condition,
            _num(r["Pick"]),
            _num(r["Pour"]),
            _num(r["Seq"]),
            _num(r["pour_given_pick"]),
            f"{_num(r['Dtc']['pick'])}/{_num(r['Dtc']['pour'])}",
            _num(r["PIn"]),
            _num(r["QDif"]),
            f"{_num(r['MAE']['pick'])}/{_num(r['MAE']['pour'])}",
            str(r["n"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    s = table["scale"]
    lines += [
        "",
        f"Scale {s['name']!r}: {s['episodes']} training demonstrations, detector "
        f"{s['detector_steps']} steps on {s['detector_scenes']} scenes, policy "
        f"{s['policy_steps']} steps; test episodes per condition: {s['eval_episodes']} "
        f"(seeds from {EVAL_SEED}), detector perception. Rates in [0, 1]; Dtc: the share of "
        "grasps / pours nearest the commanded object; PIn: the share of poured particles "
        "that landed in the bowl; QDif: the poured quantity matches the command; MAE: joint "
        "error (rad) against the expert's demonstration. Dtc and MAE are pick/pour.",
    ]
    return "\n".join(lines) + "\n"


def _stage_table(out: Path, scale: ReproduceScale, st: Stages) -> tuple[dict[str, Any], str]:
    rows = {
        c: table_row(json.loads((out / "eval" / c / "metrics.json").read_text()))
        for c in scale.conditions
    }
    table = {"scale": scale.to_dict(), "columns": list(TABLE_COLUMNS), "rows": rows}
    text = format_table(table)
    md, js = out / "table.md", out / "table.json"
    payload = json.dumps(table, indent=2) + "\n"
    if md.is_file() and js.is_file() and md.read_text() == text and js.read_text() == payload:
        st.skip("table", f"{md} is up to date")
        return table, text
    with st.run("table", f"{len(rows)} rows"):
        for path, content in ((js, payload), (md, text)):
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(content)
            tmp.replace(path)
    return table, text


def reproduce(
    out: str | Path,
    scale: str | ReproduceScale,
    workers: int = 2,
    progress: bool = True,
    log: Callable[[str], None] = log_line,
) -> ReproduceResult:
    """Run (or continue) the whole pipeline into `out`; print the table at the end.

    `scale` is a name in SCALES or a ReproduceScale. Raises ReproduceError when `out` was
    made with another scale or a stage cannot complete.
    """
    if isinstance(scale, str):
        if scale not in SCALES:
            raise unknown("scale", scale, SCALES)
        scale = SCALES[scale]
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be an integer >= 1, got {workers!r}")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise InvalidInputError(f"--out {root} exists and is not a directory")
    check_scale(root, scale)
    st = Stages(log)
    t0 = time.perf_counter()
    log(f"reproduce: scale {scale.name!r} into {root} with {workers} worker(s)")
    stage_data(root, scale, workers, progress, st)
    detector = stage_detector(root, scale, workers, st)
    policy = stage_policy(root, scale, st)
    stage_evaluate(root, scale, workers, progress, policy, detector, st)
    table, text = _stage_table(root, scale, st)
    log(f"reproduce: finished in {wall(time.perf_counter() - t0)}; {root / 'table.md'}:\n")
    log(text)
    return ReproduceResult(root, scale, dict(st.status), table, text)
