"""Shared fixtures of the sim tests: the scenes of the first seeds, sampled once."""

from __future__ import annotations

import pytest

from langpolicy.sim.scene import Scene, sample_scene

N_SCENES = 200


@pytest.fixture(scope="session")
def first_scenes() -> list[Scene]:
    """The scenes of seeds 0..199 with the default SceneConfig."""
    return [sample_scene(seed) for seed in range(N_SCENES)]
