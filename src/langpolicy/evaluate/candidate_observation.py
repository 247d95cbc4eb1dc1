"""CandidateObservation: the detector's (or the oracle's) candidates in a PickPourEnv's
observation, from the camera image at the start of each sub-task, as the runner gives them.

    env = CandidateObservation(gym.make("langpolicy/PickPour-v0"), perception="detector")
    obs, info = env.reset(seed=TEST_SEED_START)     # langpolicy.constants: the first test scene
    obs["candidates"], obs["candidate_mask"]    # (6, 5) float32, (6,) bool

The observation then holds the keys of `langpolicy.evaluate.protocol` (less the image,
unless the env gives it), so a protocol policy reads the env's observation as it is.
"""

from __future__ import annotations

import string
from typing import Any, Final

import gymnasium as gym
import numpy as np

from langpolicy.data.candidates import CandidateSlots
from langpolicy.data.task_env import PickPourEnv
from langpolicy.errors import InvalidInputError
from langpolicy.evaluate.perception import make_perception
from langpolicy.evaluate.runner import STREAM_EVAL_ORDER
from langpolicy.sim.seeds import stream

N_SLOTS: Final[int] = 6
ID_CHARSET: Final[str] = string.ascii_lowercase + string.digits + "-_"
"""Object ids ("cup-red", "bowl-small-round-blue"); "" in an empty slot."""
MAX_ID_CHARS: Final[int] = 64


class CandidateObservation(gym.ObservationWrapper[dict[str, Any], np.ndarray, dict[str, Any]]):
    """Adds ``candidates`` (6, 5), ``candidate_mask`` (6,) and ``candidate_ids`` to a
    PickPourEnv's observation; recomputed when a sub-task starts (reset, and the step the
    pick succeeds), held in between. The slot order is the evaluation's for the seed."""

    def __init__(
        self, env: gym.Env[dict[str, Any], np.ndarray], perception: str = "oracle"
    ) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, PickPourEnv):
            raise InvalidInputError(
                f"CandidateObservation wraps a langpolicy PickPourEnv, got {type(base).__name__}"
            )
        self.perception_name = perception
        make_perception(perception, np.random.default_rng(0))  # a bad name fails here
        self._perception: Any = None
        self._subtask = -1
        self._slots: CandidateSlots | None = None
        spaces = dict(env.observation_space.spaces)  # type: ignore[attr-defined]
        spaces["candidates"] = gym.spaces.Box(0.0, 1.0, (N_SLOTS, 5), dtype=np.float32)
        spaces["candidate_mask"] = gym.spaces.MultiBinary(N_SLOTS)
        ids = gym.spaces.Text(MAX_ID_CHARS, min_length=0, charset=ID_CHARSET)
        spaces["candidate_ids"] = gym.spaces.Tuple([ids] * N_SLOTS)
        self.observation_space = gym.spaces.Dict(spaces)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        base: Any = self.env.unwrapped
        rng = stream(base.scene.seed, STREAM_EVAL_ORDER)
        self._perception = make_perception(self.perception_name, rng)
        self._subtask = -1
        return self.observation(obs), info

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        base: Any = self.env.unwrapped
        if observation["subtask"] != self._subtask or self._slots is None:
            image = base.sim.render()
            self._slots = self._perception.candidates(base.sim, image, base.target_id)
            self._subtask = observation["subtask"]
        slots = self._slots
        return {
            **observation,
            "candidates": slots.features.astype(np.float32),
            "candidate_mask": slots.mask.astype(np.int8),
            "candidate_ids": tuple(slots.ids),
        }
