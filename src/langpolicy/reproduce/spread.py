"""A table row over its training seeds: the mean and standard deviation of each figure."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

from langpolicy.reproduce.rows import FEATURE_COLUMNS

SPREAD_COLUMNS: Final[tuple[str, ...]] = ("Pick", "Pour", "Seq", "QDif", "PIn")
"""Figures given as mean ± standard deviation over the seeds."""
PAIR_COLUMNS: Final[tuple[str, ...]] = ("Dtc", "MAE", "Dst")
"""Pick/pour pairs: the mean of each over the seeds."""


def mean_sd(values: Sequence[float | None]) -> dict[str, Any] | None:
    """{"mean", "sd", "n"} over the values that exist; sd is the sample standard deviation
    (n - 1 in the denominator), None for a single value; None when there is no value."""
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not xs:
        return None
    mean = sum(xs) / len(xs)
    sd = None if len(xs) < 2 else math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1))
    return {"mean": mean, "sd": sd, "n": len(xs)}


def _rate(value: Any) -> float | None:
    return None if value is None else value["rate"] if isinstance(value, dict) else value


def over_seeds(per_seed: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Row values of several seeds (render.row_values each) -> one row's summary: mean_sd
    for the rates and PIn, pairs of means for Dtc/MAE/Dst, and for each feature column the
    mean rate with the scenes' count (the same test scenes for every seed)."""
    if not per_seed:
        raise ValueError("over_seeds needs at least one seed's values")
    out: dict[str, Any] = {}
    for col in SPREAD_COLUMNS:
        out[col] = mean_sd([_rate(v.get(col)) for v in per_seed])
    for col in PAIR_COLUMNS:
        out[col] = {
            side: (mean_sd([(v.get(col) or {}).get(side) for v in per_seed]) or {}).get("mean")
            for side in ("pick", "pour")
        }
    for col in FEATURE_COLUMNS:
        rates = mean_sd([_rate(v.get(col)) for v in per_seed])
        n = max((int((v.get(col) or {}).get("n") or 0) for v in per_seed), default=0)
        out[col] = {"rate": None if rates is None else rates["mean"], "n": n}
    return out
