"""Oracle perception: candidates from the simulator's ground truth, in a seeded order."""

from __future__ import annotations

import numpy as np

from langpolicy.data.candidates import CandidateSlots, slots_from_ground_truth
from langpolicy.sim.env import TabletopEnv


class OraclePerception:
    """Every visible object with its true class and box; the slot order is drawn from `rng`
    so that no slot position gives the target away."""

    name = "oracle"

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def candidates(
        self, env: TabletopEnv, image: np.ndarray | None = None, target_id: str = ""
    ) -> CandidateSlots:
        """The scene's objects as candidate slots; `target_id` labels a known target's slot."""
        del image  # the oracle reads the simulator, not the pixels
        return slots_from_ground_truth(env.ground_truth(), target_id, self.rng)
