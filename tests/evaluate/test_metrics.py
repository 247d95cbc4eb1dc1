"""Metrics on hand-made episode records: every episode counts, CIs are Wilson's."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.metrics import (
    QDIF_THRESHOLDS,
    joint_mae,
    quantity_matches,
    rate,
    resample,
    summarize,
    wilson,
)

CUP, BOWL = "cup-red", "bowl-large-round-blue"


def event(nearest: str, target: str, dst_cm: float) -> dict[str, Any]:
    return {"step": 10, "tool": [0.6, 0.0, 0.1], "nearest": nearest, "target": target,
            "dst_cm": dst_cm, "correct": nearest == target}  # fmt: skip


def episode(
    pick: bool,
    pour: bool,
    *,
    grasp: str | None = CUP,
    poured_into: str | None = BOWL,
    in_target: int = 20,
    in_cup: int = 0,
    quantity: str = "all",
    attended: tuple[str, str] = (CUP, BOWL),
    features: str = "C",
    status: str = "ok",
    mae: tuple[float | None, float | None] = (0.1, 0.2),
) -> dict[str, Any]:
    """A record as episodes.jsonl holds it (the keys summarize reads)."""
    total = 24
    return {
        "seed": 1_000_000,
        "cup": CUP,
        "bowl": BOWL,
        "quantity": quantity,
        "pick_success": pick,
        "pour_success": pour,
        "pick_attended": attended[0],
        "pour_attended": attended[1],
        "grasp": None if grasp is None else event(grasp, CUP, 1.0),
        "pour_event": None if poured_into is None else event(poured_into, BOWL, 3.0),
        "particles_total": total,
        "particles_in_cup": in_cup,
        "particles_in_target": in_target,
        "poured_fraction": (total - in_cup) / total,
        "pour_features": features,
        "mae": {"pick": mae[0], "pour": mae[1]},
        "status": status,
    }


def never_grasp() -> dict[str, Any]:
    """Never closed the gripper, so never poured either."""
    return episode(
        False, False, grasp=None, poured_into=None, in_target=0, in_cup=24,
        attended=("cup-blue", BOWL), features="S", mae=(0.5, None),
    )  # fmt: skip


def test_wilson_interval_matches_known_values() -> None:
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson(0, 0) == (0.0, 1.0)


def test_a_never_grasp_episode_is_a_failure_not_dropped() -> None:
    eps = [episode(True, True), episode(True, False, in_target=4), never_grasp()]
    m = summarize(eps)
    assert m["n"] == 3
    assert m["pick"]["rate"] == pytest.approx(2 / 3) and m["pick"]["n"] == 3
    assert m["seq"]["rate"] == pytest.approx(1 / 3) and m["seq"]["n"] == 3
    assert m["pour_given_pick"]["rate"] == pytest.approx(1 / 2) and m["pour_given_pick"]["n"] == 2
    # no grasp and no pour count as wrong in dtc; the wrong cup was attended
    assert m["dtc"] == {"pick": pytest.approx(2 / 3), "pour": pytest.approx(2 / 3)}
    assert m["attention_accuracy"] == {"pick": pytest.approx(2 / 3), "pour": 1.0}
    # dst and pin only where there was a grasp / a pour, with that n
    assert m["dst"]["pick"] == pytest.approx(1.0) and m["dst"]["n"] == {"pick": 2, "pour": 2}
    assert m["pin"]["n"] == 2 and m["pin"]["mean"] == pytest.approx((20 / 24 + 4 / 24) / 2)
    assert m["mae"]["pick"] == pytest.approx((0.1 + 0.1 + 0.5) / 3)
    assert m["mae"]["pour"] == pytest.approx(0.2) and m["mae"]["n"] == {"pick": 3, "pour": 2}
    # two pours of everything ("all"), one of nothing
    assert m["qdif"]["rate"] == pytest.approx(2 / 3) and m["qdif"]["n"] == 3


def test_a_grasp_or_pour_over_the_wrong_object_is_not_detected() -> None:
    m = summarize(
        [episode(False, False, grasp="cup-blue", poured_into="bowl-small-round-red"),
         episode(True, True)]
    )  # fmt: skip
    assert m["dtc"] == {"pick": 0.5, "pour": 0.5}


def test_no_pour_episode_is_wrong_in_qdif_and_absent_from_pin() -> None:
    dry = episode(True, False, poured_into=None, in_target=0, in_cup=24, quantity="some")
    m = summarize([dry])
    assert m["pin"] == {"mean": None, "n": 0}
    assert m["qdif"]["rate"] == 0.0 and m["qdif"]["n"] == 1
    assert m["dtc"]["pour"] == 0.0 and m["dst"]["pour"] is None


def test_qdif_uses_the_expert_thresholds_and_writes_them() -> None:
    assert quantity_matches("some", 0.375) and not quantity_matches("some", 1.0)
    assert quantity_matches("all", 1.0) and not quantity_matches("all", 0.5)
    assert not quantity_matches("some", None)
    some = episode(True, True, in_cup=15, in_target=9, quantity="some")  # 9/24 poured
    m = summarize([some])
    assert m["qdif"]["rate"] == 1.0
    assert m["qdif"]["thresholds"] == {k: list(v) for k, v in QDIF_THRESHOLDS.items()}


def test_pour_success_by_feature_set() -> None:
    m = summarize([episode(True, True, features="C+S"), episode(True, False, features="C+S")])
    assert m["by_features"]["C+S"] == {"rate": 0.5, "n": 2}
    assert m["by_features"]["none"] == {"rate": None, "n": 0}
    assert list(m["by_features"]) == ["none", "C", "S", "F", "C+S", "C+F", "S+F", "C+S+F"]


def test_blowups_and_timeouts_are_counted() -> None:
    blown = episode(False, False, status="blowup", grasp=None, poured_into=None)
    blown.update(particles_total=None, particles_in_cup=None, particles_in_target=None)
    blown["poured_fraction"] = None
    m = summarize([blown, episode(False, False, status="timeout")])
    assert (m["n_blowup"], m["n_timeout"]) == (1, 1)
    assert m["success_constants"]["pour_min_left_fraction"] == 0.1
    assert m["pin"]["n"] == 1 and m["qdif"]["n"] == 2


def test_rate_reports_rate_ci_and_n() -> None:
    r = rate([True, False, True, True])
    assert r["rate"] == 0.75 and r["n"] == 4 and r["ci95"][0] < 0.75 < r["ci95"][1]


def test_mae_resamples_both_trajectories_to_normalized_time() -> None:
    slow = np.linspace(0, 1, 201)[:, None] * np.ones((1, 7))
    fast = np.linspace(0, 1, 11)[:, None] * np.ones((1, 7))
    assert resample(slow).shape == (100, 7)
    assert joint_mae(slow, fast) == pytest.approx(0.0, abs=1e-12)  # same path, other speed
    shifted = fast + np.array([0.1] * 6 + [5.0])  # the gripper channel is not a joint
    assert joint_mae(slow, shifted) == pytest.approx(0.1)
    assert joint_mae(slow, np.zeros((0, 7))) is None


def test_seq_needs_both_and_pour_given_pick_counts_only_picked_episodes() -> None:
    # a pour that succeeds after a failed pick (the cup knocked into the bowl): pour, not seq
    lucky = episode(False, True, grasp=None)
    eps = [lucky, episode(True, False, in_target=4), episode(True, True), never_grasp()]
    m = summarize(eps)
    assert (m["pick"]["rate"], m["pour"]["rate"], m["seq"]["rate"]) == (0.5, 0.5, 0.25)
    assert m["pour_given_pick"]["rate"] == 0.5 and m["pour_given_pick"]["n"] == 2
    only_lucky = summarize([lucky])
    assert only_lucky["seq"]["rate"] == 0.0 and only_lucky["pour"]["rate"] == 1.0
    assert only_lucky["pour_given_pick"] == {"rate": 0.0, "ci95": [0.0, 1.0], "n": 0}


def test_the_quantity_thresholds_are_the_documented_ones() -> None:
    # README: "some" 0.125-0.70, "all" >= 0.90 (the range of the expert's own pours)
    assert QDIF_THRESHOLDS == {"some": (0.125, 0.70), "all": (0.90, 1.0)}


@pytest.mark.parametrize(
    ("quantity", "fraction", "matches"),
    [
        ("some", 0.1249, False),
        ("some", 0.125, True),  # 3 of 24 particles
        ("some", 2 / 24, False),
        ("some", 0.375, True),
        ("some", 16 / 24, True),
        ("some", 0.70, True),
        ("some", 0.7001, False),
        ("some", 17 / 24, False),
        ("some", 1.0, False),
        ("all", 0.8999, False),
        ("all", 21 / 24, False),
        ("all", 0.90, True),
        ("all", 22 / 24, True),
        ("all", 1.0, True),
        ("all", 0.5, False),
        ("all", 0.0, False),
        ("some", 0.0, False),
    ],
)
def test_quantity_rule_on_both_sides_of_each_edge(
    quantity: str, fraction: float, matches: bool
) -> None:
    assert quantity_matches(quantity, fraction) is matches
    rec = episode(True, True, quantity=quantity)
    rec["poured_fraction"] = fraction
    assert summarize([rec])["qdif"]["rate"] == float(matches)


def test_an_unknown_quantity_is_refused() -> None:
    with pytest.raises(InvalidInputError, match=r"^unknown quantity 'half'"):
        quantity_matches("half", 0.5)


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        # z = 1.96: the closed forms z^2 / (n + z^2) and n / (n + z^2) at k = 0 and k = n
        (0, 10, 0.0, 3.841459 / 13.841459),
        (10, 10, 10 / 13.841459, 1.0),
        (8, 10, 0.490162, 0.943318),  # the textbook example
        (50, 100, 0.403832, 0.596168),
        (1, 2, 0.094531, 0.905469),
    ],
)
def test_wilson_against_hand_computed_values(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson(k, n)
    assert got[0] == pytest.approx(lo, abs=2e-6) and got[1] == pytest.approx(hi, abs=2e-6)


def test_rate_of_no_episodes_and_of_all_of_them() -> None:
    assert rate([]) == {"rate": 0.0, "ci95": [0.0, 1.0], "n": 0}
    r = rate([True] * 4)
    assert r["rate"] == 1.0 and r["ci95"] == pytest.approx([4 / 7.841459, 1.0])


def test_pin_takes_an_episode_that_poured_a_single_particle() -> None:
    one = episode(True, False, in_cup=23, in_target=1)
    dry = episode(True, False, in_cup=24, in_target=0)
    m = summarize([one, dry])
    assert m["pin"] == {"mean": 1.0, "n": 1}


def test_resample_interpolates_linearly_and_repeats_a_single_state() -> None:
    two = np.array([[0.0, 10.0], [1.0, 20.0]])
    out = resample(two, 5)
    assert out[:, 0].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert out[:, 1].tolist() == [10.0, 12.5, 15.0, 17.5, 20.0]
    assert resample([[3.0, 4.0]], 3).tolist() == [[3.0, 4.0]] * 3
    one_joint = resample([[0], [2]], 3)  # integers in, floats out; one column
    assert one_joint.dtype == np.float64 and one_joint.tolist() == [[0.0], [1.0], [2.0]]
    assert resample([[1], [2]], 3).dtype == np.float64
    assert resample([[1, 2]], 2).dtype == np.float64
    with pytest.raises(InvalidInputError, match=r"shape \(T >= 1, D\), got \(0, 2\)"):
        resample(np.zeros((0, 2)))
    with pytest.raises(InvalidInputError):
        resample(np.zeros(4))


def test_counts_of_blowups_and_timeouts_and_the_echoed_rule() -> None:
    statuses = ("ok", "timeout", "timeout", "timeout", "blowup")
    m = summarize([episode(False, False, status=s) for s in statuses])
    assert (m["n"], m["n_blowup"], m["n_timeout"]) == (5, 1, 3)
    assert m["success_constants"] == {
        "pick_min_lift_m": 0.05,
        "pick_hold_s": 1.0,
        "pour_min_left_fraction": 0.10,
        "pour_min_in_target_fraction": 0.5,
    }


def test_mae_of_single_state_trajectories() -> None:
    a, b = np.zeros((1, 7)), np.full((1, 7), 0.5)
    assert joint_mae(a, b) == pytest.approx(0.5)
    assert joint_mae(np.zeros((0, 7)), b) is None


def test_no_episodes_give_zero_rates_and_no_means() -> None:
    m = summarize([])
    assert m["n"] == 0 and m["pick"] == {"rate": 0.0, "ci95": [0.0, 1.0], "n": 0}
    assert m["dtc"] == {"pick": 0.0, "pour": 0.0}
    assert m["attention_accuracy"] == {"pick": 0.0, "pour": 0.0}
    assert m["mae"]["pick"] is None and m["pin"] == {"mean": None, "n": 0}


def test_refusals_are_counted_by_the_first_sentences_reason() -> None:
    def refusal(pick: str | None, pour: str | None) -> dict[str, Any]:
        e = episode(False, False, grasp=None, poured_into=None, status="refused")
        e.update(pick_grounding=pick, pour_grounding=pour)
        return e

    eps = [
        episode(True, True),  # not refused (first, so that counting goes past it)
        refusal("no_match", None),
        refusal("ambiguous", "no_match"),  # the pick sentence's reason
        refusal(None, "ambiguous"),
        refusal("ok", "ambiguous"),
        refusal(None, None),  # refused, reason not recorded: in n only
        episode(True, True),  # not refused, whatever its grounding said
    ]
    eps[-1]["pick_grounding"] = "no_match"
    assert summarize(eps)["refused"] == {"no_match": 1, "ambiguous": 3, "n": 5}
    assert summarize([episode(True, True)])["refused"] == {"no_match": 0, "ambiguous": 0, "n": 0}


def test_quantity_obeyed_counts_landed_pours_of_each_quantity() -> None:
    some_ok = episode(True, True, in_cup=15, quantity="some")  # 9/24 = 0.375
    some_too_much = episode(True, True, in_cup=0, quantity="some")  # 1.0
    some_missed = episode(True, False, in_cup=15, quantity="some")  # not a landed pour
    all_ok = episode(True, True, in_cup=0, quantity="all")
    all_short = episode(True, True, in_cup=12, quantity="all")  # 0.5
    out = summarize([some_ok, some_too_much, some_missed, all_ok, all_short, all_ok])
    assert out["quantity_obeyed"]["some"]["rate"] == 0.5
    assert out["quantity_obeyed"]["some"]["n"] == 2
    assert out["quantity_obeyed"]["all"]["rate"] == pytest.approx(2 / 3)
    assert out["quantity_obeyed"]["all"]["n"] == 3
