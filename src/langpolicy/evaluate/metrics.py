"""Success rates with Wilson 95% confidence intervals."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (0, 0 for n = 0... returns (0, 1))."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate(flags: Sequence[bool]) -> dict[str, Any]:
    """{"rate", "ci95": [lo, hi], "n"} over every episode (none is dropped)."""
    n = len(flags)
    k = sum(bool(f) for f in flags)
    lo, hi = wilson(k, n)
    return {"rate": k / n if n else 0.0, "ci95": [lo, hi], "n": n}
