"""The tables' rows against the paper: every variant is in a table, ours stands twice where
the shipped file is scored too, and the paper's figures equal those of its LaTeX source."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import pytest

from langpolicy.policy.variants import VARIANTS
from langpolicy.reproduce.paper import PAPER_FIGURES
from langpolicy.reproduce.rows import TABLES, Row, check_tables

PAPER_TABLES = Path(__file__).parent / "data" / "paper_tables.tex"


def test_the_tables_cover_every_variant_and_the_papers_rows() -> None:
    check_tables()
    used = {r.variant for t in TABLES.values() for r in t.rows}
    assert used == set(VARIANTS)
    assert [r.evaluation.mode for r in TABLES["table1"].rows] == ["gt", "cl"] * 4
    conditions = [r.evaluation.condition for r in TABLES["table3"].rows]
    assert conditions == ["normal", "illumination", "heldout_words"] * 2
    for name in ("table1", "table3"):  # ours twice: the table's recipe, the shipped file
        shipped = [r for r in TABLES[name].rows if r.shipped]
        ours = [r for r in TABLES[name].rows if r.variant == "ours" and not r.shipped]
        assert [r.evaluation for r in shipped] == [r.evaluation for r in ours]
    assert not any(r.shipped for r in TABLES["table2"].rows)
    bad = replace(TABLES["table1"], rows=(Row("x", "x", "full-rnn", shipped=True),))
    with pytest.raises(ValueError, match="a shipped row trains nothing"):
        check_tables({"table1": bad})
    for name, table in TABLES.items():
        for r in table.rows:
            assert (r.key in PAPER_FIGURES[name]) == r.paper, (name, r.key)
            if r.paper:
                assert set(PAPER_FIGURES[name][r.key]) == set(table.columns)


def _tex_rows(tex: str, label: str) -> list[list[float]]:
    body = tex[: tex.index(f"\\label{{{label}}}")]
    body = body[body.rindex("\\begin{tabular") :]
    rows = []
    for line in body.split("\\\\"):
        cells = [c.strip() for c in line.split("&")]
        numbers = [re.sub(r"\\textbf\{([^}]*)\}", r"\1", c) for c in cells]
        values = [float(c) for c in numbers if re.fullmatch(r"[0-9]+\.[0-9]+", c)]
        if len(values) >= 6:
            rows.append(values)
    return rows


def test_the_papers_figures_are_the_ones_in_its_latex_source() -> None:
    tex = PAPER_TABLES.read_text()
    for name, label in (("table1", "tab:baselines"), ("table2", "tab:results")):
        figures = PAPER_FIGURES[name]
        keys = [r.key for r in TABLES[name].rows if r.paper]
        ours = [[figures[k][c] for c in TABLES[name].columns] for k in keys]
        assert _tex_rows(tex, label) == ours, name
    generalization = _tex_rows(tex, "tab:generalization")
    t3 = [[PAPER_FIGURES["table3"][k][c] for c in TABLES["table3"].columns] for k in
          ("illumination", "heldout_words", "normal")]  # fmt: skip
    assert generalization == t3
