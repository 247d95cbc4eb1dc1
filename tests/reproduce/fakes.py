"""Hand-made episode records and metrics for the table tests (no simulator)."""

from __future__ import annotations

from typing import Any

import numpy as np

from langpolicy.evaluate.metrics import summarize


def episode(seed: int, pick: bool, pour: bool, features: str = "C") -> dict[str, Any]:
    """One episode record with what `summarize` reads."""
    return {
        "seed": seed,
        "cup": "cup-red",
        "bowl": "bowl-green-large-round",
        "quantity": "all",
        "pick_success": pick,
        "pour_success": pour,
        "pick_attended": "cup-red",
        "pour_attended": "bowl-green-large-round" if pour else "bowl-red-small-square",
        "grasp": {"nearest": "cup-red", "dst_cm": 1.5},
        "pour_event": {"nearest": "bowl-green-large-round", "dst_cm": 4.0} if pour else None,
        "mae": {"pick": 0.04, "pour": 0.06},
        "particles_total": 24,
        "particles_in_cup": 0 if pour else 24,
        "particles_in_target": 22 if pour else 0,
        "poured_fraction": 1.0 if pour else 0.0,
        "pour_features": features,
        "status": "ok",
    }


def flags(n: int, seq_share: float = 0.5, seed: int = 0) -> list[tuple[bool, bool]]:
    """(pick, pour) of `n` episodes: about `seq_share` both, and the other kinds too (a pick
    alone, a pour after a failed pick, neither), so that Seq, Pick and Pour all differ."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        ok = bool(rng.random() < seq_share)
        out.append((ok or i % 4 in (0, 2), ok or i % 4 == 1))
    return out


def records(n: int, seq_share: float = 0.5, seed: int = 0) -> list[dict[str, Any]]:
    return [
        episode(1_000_000 + i, pick=pick, pour=pour, features="C")
        for i, (pick, pour) in enumerate(flags(n, seq_share, seed))
    ]


def metrics(n: int, seq_share: float = 0.5, seed: int = 0) -> dict[str, Any]:
    """metrics.json of `n` episodes, about `seq_share` of them fully successful."""
    m = summarize(records(n, seq_share, seed))
    m["n_skipped"] = 0
    return m
