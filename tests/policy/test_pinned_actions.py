"""Golden-master pin of the policy package's behaviour, for the reshaping of policy/ into
model, objective and runtime (issue 22): what the shipped policy sends on 3 fixed scenes,
and what seeded untrained variants compute, equal the values recorded before the change
(data/pinned_actions.json, written by data/record_pins.py) to 2e-5, the rounding of
another CPU.

The pin says nothing about whether the actions are good; it proves that a refactor left
them as they were. The shipped ensemble is pinned on its batched step and each member on
its own step; the targets, phi, the attention at reset and at every step, and the last
predicted trajectory; the training losses of ours (every step and sampled steps), FF-step,
a loss ablation, the RNN controller and FF-attention with their gradient norms; and the
FF-step run time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from .pinned import pinned

FIXTURE = Path(__file__).parent / "data" / "pinned_actions.json"
TOL = 2e-5
"""float32 sums round differently on other CPUs' vector units: the values recorded on an
Intel Xeon differ by up to 4.5e-6 on an AMD EPYC (2026-12-21), the same code on both."""
GRAD_TOL = 1e-4
"""A gradient sums many more terms."""


@pytest.fixture(scope="module")
def now() -> dict[str, list[float]]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as recorded: one order of the sums
    try:
        return pinned()
    finally:
        torch.set_num_threads(threads)


def test_the_pin_covers_what_was_recorded(now: dict[str, list[float]]) -> None:
    recorded = json.loads(FIXTURE.read_text())
    assert sorted(now) == sorted(recorded)
    assert any(k.startswith("shipped/2/") for k in recorded)  # the three scenes
    assert len(recorded) > 100


def test_the_actions_and_losses_equal_the_recorded_ones(now: dict[str, list[float]]) -> None:
    recorded = json.loads(FIXTURE.read_text())
    for key, want in recorded.items():
        tol = GRAD_TOL if key.startswith("grad/") else TOL
        np.testing.assert_allclose(now[key], want, rtol=tol, atol=tol, err_msg=key)


def test_the_comparison_can_fail(now: dict[str, list[float]]) -> None:
    """A change of 1e-4 in one target is caught, one of 1e-6 is not: the
    tolerance sits between a behaviour change and the rounding of another CPU."""
    recorded = json.loads(FIXTURE.read_text())
    key = "shipped/0/0/targets"
    for step, caught in ((1e-4, True), (1e-6, False)):
        moved = list(recorded[key])
        moved[3] += step
        if caught:
            with pytest.raises(AssertionError):
                np.testing.assert_allclose(moved, recorded[key], rtol=TOL, atol=TOL)
        else:
            np.testing.assert_allclose(moved, recorded[key], rtol=TOL, atol=TOL)
