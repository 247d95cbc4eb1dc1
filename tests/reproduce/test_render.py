"""The table writer renders a hand-made results file: ours [CI] beside the paper's figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from langpolicy.reproduce.render import cell, format_results, row_values
from langpolicy.reproduce.tables import write_table

from .fakes import flags, metrics

RESULTS: dict[str, Any] = {
    "table": "table1",
    "title": "Baselines",
    "paper_label": "the paper's Table 3 (tab:baselines)",
    "columns": ["Pick", "Pour", "Seq", "Dtc", "PIn", "MAE"],
    "scale": {"name": "small", "episodes": 600, "val_episodes": 60},
    "budget": {"steps": 3000, "minutes": 30.0, "batch_size": 64, "lr": 0.001},
    "evaluation": {"episodes": 50, "seed": 1000000},
    "notes": ["A note of this table."],
    "rows": [
        {
            "key": "full-rnn-gt",
            "label": "Full RNN (GT)",
            "status": "done",
            "run": "0123456789abcdef",
            "n": 50,
            "train": {"step": 3000, "samples": 1200, "used_s": 1500.0, "stopped_by": "steps"},
            "paper": {"Pick": 0.58, "Pour": 0.0, "Seq": 0.0, "Dtc": 0.52, "PIn": 0.07, "MAE": 0.3},
            "values": {
                "Pick": {"rate": 0.62, "ci95": [0.48, 0.74], "n": 50},
                "Pour": {"rate": 0.1, "ci95": [0.04, 0.21], "n": 50},
                "Seq": {"rate": 0.06, "ci95": [0.02, 0.16], "n": 50},
                "Dtc": {"pick": 0.9, "pour": 0.42},
                "PIn": 0.123,
                "MAE": {"pick": 0.2, "pour": None},
            },
        },
        {
            "key": "ours-gt",
            "label": "Ours (GT)",
            "status": "done",
            "n": 50,
            "train": {"step": 2100, "samples": 1200, "used_s": 1800.0, "stopped_by": "budget"},
            "paper": None,
            "values": {"Seq": {"rate": 0.5, "ci95": [0.36, 0.64], "n": 50}},
        },
        {"key": "ours-cl", "label": "Ours (CL)", "status": "pending", "paper": {"Seq": 0.84}},
    ],
}


def _table_lines(md: str) -> list[list[str]]:
    rows = [line for line in md.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in rows]


def test_a_hand_made_results_file_renders_each_cell_as_ours_ci_and_the_paper() -> None:
    md = format_results(RESULTS)
    assert md.startswith("# Baselines\n")
    assert "`langpolicy reproduce table1 --scale small`" in md
    header, *rows = _table_lines(md)
    assert header == [
        "#", "Row", "Pick", "Pour", "Seq", "Dtc pick/pour", "PIn", "MAE pick/pour (rad)", "n",
        "train",
    ]  # fmt: skip
    assert len(rows) == 3
    done = rows[0]
    assert done[:2] == ["1", "Full RNN (GT)"]
    assert done[2] == "0.62 [0.48, 0.74] · 0.58"
    assert done[4] == "0.06 [0.02, 0.16] · 0.00"
    assert done[5] == "0.90/0.42 · 0.52"
    assert done[6] == "0.12 · 0.07"
    assert done[7] == "0.20/– · 0.30"
    assert done[8:] == ["50", "3000 steps, 1200 samples, 25 min"]
    beyond = rows[1]
    assert beyond[2] == "– · –" and beyond[4] == "0.50 [0.36, 0.64] · –"
    assert beyond[-1] == "2100 steps, 1200 samples, 30 min (budget)"
    pending = rows[2]
    assert pending[4] == "– · 0.84" and pending[-2:] == ["–", "pending"]
    assert "3000 steps or 30 min" in md and "A note of this table." in md
    assert "Wilson 95% CIs" in md


def test_the_cells_of_dst_and_feature_columns() -> None:
    assert cell("Dst", {"pick": 1.234, "pour": 4.56}, 4.85) == "1.2/4.6 · 4.8"
    assert cell("C", {"rate": 0.5, "n": 8}, 0.83) == "0.50 (n 8) · 0.83"
    assert cell("S", {"rate": None, "n": 0}, 0.85) == "– · 0.85"


def test_row_values_read_every_column_from_a_metrics_file() -> None:
    v = row_values(metrics(20, seq_share=0.5))
    want = flags(20, seq_share=0.5)  # counted here, not by summarize
    pick, pour = sum(a for a, _ in want), sum(b for _, b in want)
    seq = sum(a and b for a, b in want)
    assert pick != seq != pour  # the fakes tell the three apart
    assert (v["Pick"]["rate"], v["Pour"]["rate"], v["Seq"]["rate"]) == (
        pick / 20, pour / 20, seq / 20,
    )  # fmt: skip
    assert v["C"] == {"rate": pour / 20, "n": 20}
    assert set(v) == {
        "Pick", "Pour", "Seq", "QDif", "Dtc", "MAE", "Dst", "PIn",
        "None", "C", "S", "F", "C+S", "C+F", "S+F", "C+S+F",
    }  # fmt: skip
    assert v["Seq"]["n"] == 20 and 0 <= v["Seq"]["ci95"][0] <= v["Seq"]["rate"]
    assert v["C"]["n"] == 20 and v["S"] == {"rate": None, "n": 0}
    assert set(v["Dtc"]) == {"pick", "pour"}


def test_write_table_writes_json_markdown_and_a_bar_chart(tmp_path: Path) -> None:
    paths = write_table(RESULTS, tmp_path / "results")
    assert {p.name for p in paths.values()} == {"table1.json", "table1.md", "table1.png"}
    assert json.loads(paths["json"].read_text()) == RESULTS
    assert paths["md"].read_text() == format_results(RESULTS)
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [
        "table1.json", "table1.md", "table1.png",
    ]  # fmt: skip
