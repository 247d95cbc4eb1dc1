"""The paper's figures for Tables 1-3, copied from its LaTeX source (tab:baselines, tab:results,
tab:generalization)."""

from __future__ import annotations

from typing import Final

Figures = dict[str, float]

_T2_COLUMNS: Final[tuple[str, ...]] = (
    "Pick", "Pour", "Seq", "Dtc", "PIn", "QDif", "MAE", "Dst",
    "None", "C", "S", "F", "C+S", "C+F", "S+F", "C+S+F",
)  # fmt: skip
_T2_ROWS: Final[str] = """
 1 0.57 0.53 0.28 0.83 0.61 0.79 0.15 9.33 0.83 0.36 0.69 1.00 0.31 0.00 0.90 0.56
 2 0.00 0.44 0.00 0.67 0.57 0.74 0.17 20.78 1.00 0.33 0.62 0.50 0.27 0.00 0.80 0.3
 3 0.62 0.84 0.51 0.97 0.89 0.94 0.12 4.16 0.83 0.89 0.85 1.00 0.82 0.67 0.80 0.67
 4 0.00 0.01 0.00 0.41 0.14 0.60 0.22 25.63 0.00 0.00 0.00 0.00 0.07 0.00 0.00 0.00
 5 0.02 0.00 0.00 0.44 0.17 0.71 0.38 19.72 0.00 0.00 0.00 0.00 0.00 0.00 0.00 0.00
 6 0.91 0.87 0.79 0.96 0.93 0.96 0.06 4.41 1.00 0.86 0.87 0.88 0.82 0.67 1.00 0.89
 7 0.69 0.15 0.10 0.67 0.36 0.55 0.18 13.92 0.33 0.06 0.23 0.50 0.00 0.00 0.50 0.00
 8 0.58 0.17 0.10 0.69 0.39 0.65 0.20 11.57 0.67 0.09 0.15 0.67 0.08 0.00 0.30 0.0
 9 0.54 0.55 0.29 0.86 0.65 0.67 0.11 7.17 0.83 0.42 0.69 1.00 0.35 0.33 0.90 0.44
10 0.80 0.72 0.59 0.90 0.84 0.91 0.13 8.81 0.83 0.71 0.85 1.00 0.71 0.33 0.70 0.56
11 0.94 0.86 0.80 0.94 0.95 0.94 0.05 4.12 0.67 0.86 0.92 1.00 0.88 0.33 0.90 1.00
12 0.98 0.85 0.84 0.94 0.94 0.94 0.05 4.85 0.83 0.83 0.85 1.00 0.88 1.00 0.70 0.89
"""
"""tab:results as printed, one line per row: the row number, then the 16 columns."""
_T2_KEYS: Final[tuple[str, ...]] = (
    "loss-trajectory-only",
    "loss-no-attention",
    "loss-attention-trajectory",
    "ff-attention",
    "rnn-controller",
    "ff-step",
    "data-2500",
    "data-5000",
    "data-10000",
    "data-20000",
    "data-30000",
    "ours",
)
"""Our row keys of the paper's rows 1-12."""
_T13_COLUMNS: Final[tuple[str, ...]] = ("Pick", "Pour", "Seq", "Dtc", "PIn", "MAE")
_T1_ROWS: Final[dict[str, str]] = {
    "full-rnn-gt": "0.58 0.00 0.00 0.52 0.07 0.30",
    "full-rnn-cl": "0.00 0.00 0.00 0.39 0.07 0.39",
    "pay-attention-gt": "0.23 0.08 0.00 0.66 0.41 0.13",
    "pay-attention-cl": "0.00 0.00 0.00 0.52 0.06 0.53",
    "ours-cl": "0.98 0.85 0.84 0.94 0.94 0.05",
}
_T3_ROWS: Final[dict[str, str]] = {
    "normal": "0.98 0.85 0.84 0.94 0.94 0.05",
    "illumination": "0.93 0.67 0.62 0.84 0.81 0.07",
    "heldout_words": "0.93 0.69 0.64 0.86 0.83 0.09",
}


def _table(columns: tuple[str, ...], rows: dict[str, str]) -> dict[str, Figures]:
    """Rows as in the .tex ("0.57 0.53 ...") -> {column: figure}."""
    return {k: dict(zip(columns, map(float, v.split()), strict=True)) for k, v in rows.items()}


def _numbered(keys: tuple[str, ...], text: str) -> dict[str, str]:
    lines = [line.split(maxsplit=1) for line in text.strip().splitlines()]
    if [int(n) for n, _ in lines] != list(range(1, len(keys) + 1)):
        raise AssertionError("the paper's rows are numbered 1..n")
    return {k: figures for k, (_, figures) in zip(keys, lines, strict=True)}


PAPER_FIGURES: Final[dict[str, dict[str, Figures]]] = {
    "table1": _table(_T13_COLUMNS, _T1_ROWS),
    "table2": _table(_T2_COLUMNS, _numbered(_T2_KEYS, _T2_ROWS)),
    "table3": _table(_T13_COLUMNS, _T3_ROWS),
}
"""table -> row key -> column -> the paper's figure (rates in [0, 1], MAE in rad, Dst in cm;
the paper gives one Dtc and one MAE per row where ours are pick/pour)."""
PAPER_LABELS: Final[dict[str, str]] = {
    "table1": "the paper's Table 3 (tab:baselines)",
    "table2": "the paper's Table 1 (tab:results)",
    "table3": "the paper's Table 2 (tab:generalization)",
}
"""Our table numbers follow the issue (1: baselines, 2: ablations, 3: generalization); the
paper prints them in another order."""
PAPER_EPISODES: Final[int] = 20_000
"""The paper's training set: 40,000 samples = 20,000 demonstrations (two sub-tasks each)."""
