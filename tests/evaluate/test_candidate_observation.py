"""The candidate wrapper puts the oracle's candidates of the seed's scene into the env's
observation, inside its space, in the keys a protocol policy reads."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from langpolicy.data.task_env import PickPourEnv
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.candidate_observation import CandidateObservation
from langpolicy.evaluate.protocol import ModulePolicy
from langpolicy.sim.objects import object_class
from langpolicy.sim.scene import sample_scene
from policy.conftest import make_policy


def test_the_candidates_are_the_scenes_objects_with_their_classes() -> None:
    env = CandidateObservation(PickPourEnv(), perception="oracle")
    obs, _ = env.reset(seed=1_000_003)
    assert env.observation_space.contains(obs)
    scene = sample_scene(1_000_003)
    ids = [i for i, m in zip(obs["candidate_ids"], obs["candidate_mask"], strict=True) if m]
    assert sorted(ids) == sorted(scene.ids)  # every object is in view at the start
    for slot, object_id in enumerate(obs["candidate_ids"]):
        if object_id:
            assert obs["candidates"][slot, 0] == pytest.approx(
                object_class(object_id).class_value, abs=1e-6
            )
            x0, y0, x1, y1 = obs["candidates"][slot, 1:]
            assert 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1
        else:
            assert not obs["candidates"][slot].any()
    # held between sub-task starts, and readable by a protocol policy
    policy = ModulePolicy(make_policy(), 0.95)
    policy.reset(obs["instruction"], obs)
    assert set(policy.attention) == set(scene.ids)
    after, *_ = env.step(policy.act(obs).target)
    assert np.array_equal(after["candidates"], obs["candidates"])
    assert after["candidate_ids"] == obs["candidate_ids"]


def test_it_wraps_a_pick_pour_env_and_a_known_perception_only() -> None:
    with pytest.raises(InvalidInputError, match="wraps a langpolicy PickPourEnv"):
        CandidateObservation(gym.make("CartPole-v1"))
    with pytest.raises(InvalidInputError, match="unknown perception 'camera'"):
        CandidateObservation(PickPourEnv(), perception="camera")
