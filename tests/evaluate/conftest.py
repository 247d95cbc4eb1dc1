"""The scene the runner's rule tests share (seed SEED of tests/evaluate/runner_cases.py)."""

from __future__ import annotations

import pytest

from evaluate.runner_cases import SEED
from langpolicy.sim.scene import Scene, sample_scene


@pytest.fixture(scope="module")
def scene() -> Scene:
    s = sample_scene(SEED)
    assert s.ids == ("cup-red", "cup-blue", "bowl-small-square-yellow")
    assert (s.task.cup, s.task.bowl, s.task.quantity) == (
        "cup-red",
        "bowl-small-square-yellow",
        "some",
    )
    return s
