"""Success rates with Wilson 95% confidence intervals, and every metric of metrics.json."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

import numpy as np

from langpolicy.constants import N_JOINTS
from langpolicy.errors import InvalidInputError, unknown
from langpolicy.lang.describe import FEATURE_SET_NAMES
from langpolicy.sim.success import SUCCESS_CONSTANTS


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


# --- the paper's execution statistics over episode records ----------------------------------

QDIF_THRESHOLDS: Final[dict[str, tuple[float, float]]] = {"some": (0.125, 0.70), "all": (0.90, 1.0)}
"""The poured share (left the cup / total) that counts as each commanded quantity, taken from
the expert's own distribution (benchmarks/expert_eval.py, 500 seeds, 24 particles a cup):
its "some" pours span 0.125-0.667 (median 0.375), its "all" pours 0.958-1.0."""
RESAMPLE_POINTS: Final[int] = 100
"""MAE compares trajectories resampled to this many points of normalized time."""
SUBTASKS: Final[tuple[str, str]] = ("pick", "pour")


def resample(
    states: Sequence[Sequence[float]] | np.ndarray, n: int = RESAMPLE_POINTS
) -> np.ndarray:
    """(T, D) -> (n, D): linear interpolation over normalized time 0..1 (T >= 1)."""
    a = np.asarray(states, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 1:
        raise InvalidInputError(f"states must have shape (T >= 1, D), got {a.shape}")
    if a.shape[0] == 1:
        return np.repeat(a, n, axis=0)
    src = np.linspace(0.0, 1.0, a.shape[0])
    dst = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(dst, src, a[:, j]) for j in range(a.shape[1])], axis=1)


def joint_mae(
    executed: Sequence[Sequence[float]] | np.ndarray, demo: Sequence[Sequence[float]] | np.ndarray
) -> float | None:
    """Mean absolute error (rad) of the 6 arm joints, both resampled to normalized time;
    None when either trajectory is empty."""
    if len(executed) == 0 or len(demo) == 0:
        return None
    a = resample(np.asarray(executed)[:, :N_JOINTS])
    b = resample(np.asarray(demo)[:, :N_JOINTS])
    return float(np.abs(a - b).mean())


def quantity_matches(quantity: str, poured_fraction: float | None) -> bool:
    """Whether the poured share falls in the commanded class (QDIF_THRESHOLDS)."""
    if quantity not in QDIF_THRESHOLDS:
        raise unknown("quantity", quantity, tuple(QDIF_THRESHOLDS))
    if poured_fraction is None:
        return False
    lo, hi = QDIF_THRESHOLDS[quantity]
    return lo <= poured_fraction <= hi


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _event_hits(episodes: Sequence[dict[str, Any]], key: str, target: str) -> list[bool]:
    """Per episode: the event happened and the tool was nearest the target (no event: wrong)."""
    return [e[key] is not None and e[key]["nearest"] == e[target] for e in episodes]


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Every metric of metrics.json over episode records (each episode counts in every
    denominator; an episode that never grasps or never pours is a failure, not dropped)."""
    pick = [bool(e["pick_success"]) for e in episodes]
    pour = [bool(e["pour_success"]) for e in episodes]
    seq = [a and b for a, b in zip(pick, pour, strict=True)]
    given = [b for a, b in zip(pick, pour, strict=True) if a]
    events = {"pick": "grasp", "pour": "pour_event"}
    targets = {"pick": "cup", "pour": "bowl"}
    dtc = {k: _rate_value(_event_hits(episodes, events[k], targets[k])) for k in SUBTASKS}
    attention = {
        k: _rate_value([e[f"{k}_attended"] == e[targets[k]] for e in episodes]) for k in SUBTASKS
    }
    mae_values = {
        k: [e["mae"][k] for e in episodes if (e.get("mae") or {}).get(k) is not None]
        for k in SUBTASKS
    }
    dst_values = {
        k: [e[events[k]]["dst_cm"] for e in episodes if e[events[k]] is not None] for k in SUBTASKS
    }
    pin = _pin_values(episodes)
    qdif = rate([quantity_matches(e["quantity"], e["poured_fraction"]) for e in episodes])
    qdif["thresholds"] = {k: list(v) for k, v in QDIF_THRESHOLDS.items()}
    return {
        "n": len(episodes),
        "pick": rate(pick),
        "pour": rate(pour),
        "seq": rate(seq),
        "pour_given_pick": rate(given),
        "dtc": dtc,
        "attention_accuracy": attention,
        "mae": {
            **{k: _mean(v) for k, v in mae_values.items()},
            "n": {k: len(v) for k, v in mae_values.items()},
        },
        "dst": {
            **{k: _mean(v) for k, v in dst_values.items()},
            "n": {k: len(v) for k, v in dst_values.items()},
        },
        "pin": {"mean": _mean(pin), "n": len(pin)},
        "qdif": qdif,
        "by_features": _by_features(episodes),
        "quantity_obeyed": quantity_obeyed(episodes),
        "refused": refused(episodes),
        "n_blowup": sum(e["status"] == "blowup" for e in episodes),
        "n_timeout": sum(e["status"] == "timeout" for e in episodes),
        "success_constants": dict(SUCCESS_CONSTANTS),
    }


def _pin_values(episodes: Sequence[dict[str, Any]]) -> list[float]:
    """PIn per episode that poured anything: the share of what left the cup that landed in
    the target bowl."""
    return [
        e["particles_in_target"] / (e["particles_total"] - e["particles_in_cup"])
        for e in episodes
        if e["particles_total"] is not None and e["particles_total"] > e["particles_in_cup"]
    ]


def _by_features(episodes: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Pour success per feature set the pour sentence used (Table 1's last columns)."""
    by_features: dict[str, dict[str, Any]] = {}
    for name in FEATURE_SET_NAMES:
        flags = [bool(e["pour_success"]) for e in episodes if e.get("pour_features") == name]
        by_features[name] = {"rate": _rate_value(flags) if flags else None, "n": len(flags)}
    return by_features


def refused(episodes: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Episodes the robot refused before moving, by the first sentence's reason: it fitted
    no object ("no_match") or several ("ambiguous"). Each is also a failure in every rate."""
    counts = {"no_match": 0, "ambiguous": 0, "n": 0}
    for e in episodes:
        if e.get("status") != "refused":
            continue
        counts["n"] += 1
        reasons = [e.get(f"{k}_grounding") for k in SUBTASKS]
        reason = next((r for r in reasons if r in ("no_match", "ambiguous")), None)
        if reason is not None:
            counts[reason] += 1
    return counts


def quantity_obeyed(episodes: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per commanded quantity, among the pours that landed (pour success): the share whose
    poured fraction falls in the commanded class (QDIF_THRESHOLDS)."""
    out = {}
    for q in QDIF_THRESHOLDS:
        flags = [
            quantity_matches(q, e["poured_fraction"])
            for e in episodes
            if e["quantity"] == q and e["pour_success"]
        ]
        out[q] = rate(flags)
    return out


def _rate_value(flags: Sequence[bool]) -> float:
    return sum(bool(f) for f in flags) / len(flags) if flags else 0.0
