"""Metrics on hand-made episode records: every episode counts, CIs are Wilson's."""

from __future__ import annotations

from typing import Any

import pytest

from langpolicy.evaluate.evaluate import summarize
from langpolicy.evaluate.metrics import rate, wilson


def episode(pick: bool, pour: bool, grasped: bool = True, status: str = "ok") -> dict[str, Any]:
    return {
        "seed": 1_000_000,
        "cup": "cup-red",
        "bowl": "bowl-large-round-blue",
        "pick_success": pick,
        "pour_success": pour,
        "pick": {"attended": "cup-red" if grasped else "cup-blue"},
        "pour": {"attended": "bowl-large-round-blue"} if grasped else None,
        "status": status,
    }


def test_wilson_interval_matches_known_values() -> None:
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson(0, 0) == (0.0, 1.0)


def test_a_never_grasp_episode_is_a_failure_not_dropped() -> None:
    eps = [episode(True, True), episode(True, False), episode(False, False, grasped=False)]
    m = summarize(eps)
    assert m["n"] == 3
    assert m["pick"]["rate"] == pytest.approx(2 / 3) and m["pick"]["n"] == 3
    assert m["seq"]["rate"] == pytest.approx(1 / 3) and m["seq"]["n"] == 3
    assert m["pour_given_pick"]["rate"] == pytest.approx(1 / 2) and m["pour_given_pick"]["n"] == 2
    # 6 sub-tasks: the never-grasp episode attended the wrong cup and had no pour
    assert m["attention_accuracy"] == pytest.approx(4 / 6)


def test_blowups_and_timeouts_are_counted() -> None:
    m = summarize([episode(False, False, status="blowup"), episode(False, False, status="timeout")])
    assert (m["n_blowup"], m["n_timeout"]) == (1, 1)
    assert m["success_constants"]["pour_min_left_fraction"] == 0.1


def test_rate_reports_rate_ci_and_n() -> None:
    r = rate([True, False, True, True])
    assert r["rate"] == 0.75 and r["n"] == 4 and r["ci95"][0] < 0.75 < r["ci95"][1]
