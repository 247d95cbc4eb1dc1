"""The grounding check on the gymnasium env: ask whether an instruction fits the scene
before acting on it.

    env = GroundingCheck(TabletopEnv())
    env.reset(seed=7)
    answer = env.ground("grab the green cup", "pick")
    if not answer.ok:
        print(answer.message)    # "I see no green cup. On the table: ..."

The objects are the ones visible in the current camera image, with their true classes
(the simulator's oracle), or the detector's when `perception="detector"`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from langpolicy.grounding.parser import Grounder, load_grounder
from langpolicy.grounding.resolve import Grounding, Seen, ground, seen_from_slots
from langpolicy.sim import gymnasium as gym
from langpolicy.sim.objects import object_class


class GroundingCheck(gym.Wrapper):
    """Wraps a `TabletopEnv`; `ground(text, subtask)` resolves an instruction against what
    the camera sees now. Stepping and resetting are the wrapped env's."""

    def __init__(
        self, env: gym.Env, grounder: Grounder | None = None, perception: str = "oracle"
    ) -> None:
        super().__init__(env)
        self.grounder = grounder or load_grounder()
        self.perception = perception
        self._detector: Any = None

    def seen(self) -> list[Seen]:
        """The objects in the current camera image."""
        base: Any = self.env.unwrapped
        if self.perception == "oracle":
            return [  # x: the box's horizontal centre (normalized x0, y0, x1, y1)
                Seen(str(o["id"]), object_class(str(o["id"])), (o["bbox"][0] + o["bbox"][2]) / 2)
                for o in base.ground_truth()
                if o.get("bbox") is not None
            ]
        if self._detector is None:
            from langpolicy.perception.detector import DetectorPerception

            self._detector = DetectorPerception.load()
        slots = self._detector.candidates(base, base.render(), "")
        return seen_from_slots(slots.ids, slots.features, np.asarray(slots.mask))

    def ground(self, text: str, subtask: str) -> Grounding:
        """Resolve `text` for `subtask` ("pick" or "pour") against the current image."""
        return ground(self.grounder.parse(text), subtask, self.seen())
