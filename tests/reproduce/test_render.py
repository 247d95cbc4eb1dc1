"""The table writer renders a hand-made results file: ours (mean ± sd over the training seeds,
how many seeds are done, each seed's figures) beside the paper's figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from langpolicy.reproduce.render import cell, format_results, row_values
from langpolicy.reproduce.tables import write_table

from .fakes import flags, metrics


def _seed(seed: int | None, pick: float, seq: float) -> dict[str, Any]:
    """One finished seed of a row, as tables._fill records it."""
    return {
        "seed": seed,
        "status": "done",
        "run": f"run{seed}",
        "n": 50,
        "train": {"step": 3000, "samples": 1200, "used_s": 1500.0},
        "values": {"Pick": {"rate": pick}, "Pour": {"rate": seq}, "Seq": {"rate": seq}},
    }


RESULTS: dict[str, Any] = {
    "table": "table1",
    "title": "Baselines",
    "paper_label": "the paper's Table 3 (tab:baselines)",
    "columns": ["Pick", "Pour", "Seq", "Dtc", "PIn", "MAE"],
    "scale": {"name": "small", "episodes": 600, "val_episodes": 60},
    "budget": {"steps": 3000, "seeds": [0, 1, 2], "batch_size": 64, "lr": 0.001},
    "evaluation": {"episodes": 50, "seed": 1000000},
    "command": "langpolicy reproduce table1 --scale small --out DIR",
    "provenance": {"cpu": "A CPU", "cpu_count": 2, "date": "2026-12-18T10:00:00Z"},
    "notes": ["A note of this table."],
    "rows": [
        {
            "key": "full-rnn-gt",
            "label": "Full RNN (GT)",
            "status": "partial",
            "paper": {"Pick": 0.58, "Pour": 0.0, "Seq": 0.0, "Dtc": 0.52, "PIn": 0.07, "MAE": 0.3},
            "seeds": [_seed(0, 0.6, 0.1), _seed(1, 0.7, 0.2), {"seed": 2, "status": "pending"}],
            "values": {
                "Pick": {"mean": 0.65, "sd": 0.0707, "n": 2},
                "Pour": {"mean": 0.15, "sd": 0.0707, "n": 2},
                "Seq": {"mean": 0.15, "sd": 0.0707, "n": 2},
                "Dtc": {"pick": 0.9, "pour": 0.42},
                "PIn": {"mean": 0.123, "sd": None, "n": 1},
                "MAE": {"pick": 0.2, "pour": None},
            },
        },
        {
            "key": "shipped-cl",
            "label": "Ours, shipped policy (CL)",
            "status": "done",
            "shipped": True,
            "paper": None,
            "seeds": [_seed(None, 0.9, 0.5)],
            "values": {"Seq": {"mean": 0.5, "sd": None, "n": 1}},
        },
        {
            "key": "ours-cl",
            "label": "Ours (CL)",
            "status": "pending",
            "paper": {"Seq": 0.84},
            "seeds": [{"seed": s, "status": "pending"} for s in (0, 1, 2)],
        },
    ],
}


def _table_lines(md: str) -> list[list[str]]:
    rows = [line for line in md.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in rows]


def test_a_hand_made_results_file_renders_mean_sd_seeds_done_and_the_paper() -> None:
    md = format_results(RESULTS)
    assert md.startswith("# Baselines\n") and "Scale **small**" in md
    assert "`langpolicy reproduce table1 --scale small --out DIR`" in md
    assert "2026-12-18T10:00:00Z on A CPU (2 cores" in md
    main, per_seed = md.split("## Per seed")
    header, *rows = _table_lines(main)
    assert header == [
        "#", "Row", "Pick", "Pour", "Seq", "Dtc pick/pour", "PIn", "MAE pick/pour (rad)",
        "seeds", "n", "train",
    ]  # fmt: skip
    assert len(rows) == 3
    partial = rows[0]
    assert partial[:2] == ["1", "Full RNN (GT)"]
    assert partial[2] == "0.65 ± 0.07 · 0.58" and partial[4] == "0.15 ± 0.07 · 0.00"
    assert partial[5] == "0.90/0.42 · 0.52"
    assert partial[6] == "0.12 · 0.07"  # one value: no spread
    assert partial[7] == "0.20/– · 0.30"
    assert partial[8:] == ["2 of 3 seeds", "50", "3000 steps, 1200 samples"]
    shipped = rows[1]
    assert shipped[4] == "0.50 · –" and shipped[8:] == ["shipped file", "50", "the shipped policy"]
    pending = rows[2]
    assert pending[2] == "– · –" and pending[4] == "– · 0.84"
    assert pending[8:] == ["pending (0 of 3 seeds)", "–", "pending"]
    seed_rows = _table_lines(per_seed)[1:]
    assert seed_rows == [
        ["1", "Full RNN (GT)", "0", "0.60", "0.10", "0.10", "50", "run0"],
        ["1", "Full RNN (GT)", "1", "0.70", "0.20", "0.20", "50", "run1"],
        ["2", "Ours, shipped policy (CL)", "shipped", "0.90", "0.50", "0.50", "50", "runNone"],
    ]
    assert "3000 steps (no wall-clock limit)" in md and "training seeds 0, 1, 2" in md
    assert "A note of this table." in md


def test_a_table_with_no_finished_seed_says_so_in_the_per_seed_part() -> None:
    empty = {**RESULTS, "rows": [RESULTS["rows"][2]]}
    per_seed = format_results(empty).split("## Per seed")[1]
    assert _table_lines(per_seed)[1][:2] == ["–", "no seed finished yet"]


def test_the_cells_of_dst_and_feature_columns() -> None:
    assert cell("Dst", {"pick": 1.234, "pour": 4.56}, 4.85) == "1.2/4.6 · 4.8"
    assert cell("Seq", {"mean": 0.5, "sd": 0.125, "n": 3}, 0.84) == "0.50 ± 0.12 · 0.84"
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
