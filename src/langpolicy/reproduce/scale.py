"""The scales of `langpolicy reproduce` (how big each stage is) and DIR/reproduce.json."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

from langpolicy.constants import TEST_SEED_START, VALIDATION_SEED_START
from langpolicy.errors import InvalidInputError, LangPolicyError, unknown
from langpolicy.perception.network import NetworkConfig
from langpolicy.policy.config import PolicyConfig

REPRODUCE_VERSION: Final[int] = 1
TRAIN_SEED: Final[int] = 0
VAL_SEED: Final[int] = VALIDATION_SEED_START
"""The validation demonstrations start at the first validation seed (langpolicy.sim.seeds)."""
EVAL_SEED: Final[int] = TEST_SEED_START
"""Evaluation scenes start at the first test seed."""

CONDITIONS: Final[dict[str, dict[str, bool]]] = {
    "normal": {},
    "illumination": {"illumination": True},
    "heldout_words": {"heldout_words": True},
    "push": {"push": True},
}
"""The paper's test conditions: the evaluate_seeds flags each one sets."""


class ReproduceError(LangPolicyError):
    """A stage could not complete, or DIR belongs to another scale."""


@dataclass(frozen=True)
class ReproduceScale:
    """How big each stage of `reproduce` is. Two scales ship (`SCALES`):

    * ``small``: 600 training and 60 validation demonstrations, a detector trained 1200 steps
      on 1500 scenes, the policy trained 3000 steps, 50 evaluation episodes in the normal
      condition only. Meant to run the whole pipeline in about an hour on 2 cores: a check
      that everything works end to end, not the paper's numbers.
    * ``medium``: the shipped policy's 4000 demonstrations and 12000 steps, 100 evaluation
      episodes per condition; meant for the tables on given data and detector.
    * ``paper``: 5000 training and 150 validation demonstrations, a detector trained 3500
      steps on 6000 scenes, the policy trained 20000 steps, 200 evaluation episodes in each
      of the four conditions (normal, held-out illumination, held-out words, push): the
      paper's Table 1.

    Tests build tiny scales directly; `detector_network` and `policy` (None: the defaults)
    exist for them.
    """

    name: str
    episodes: int
    """Training demonstrations (seeds from 0 whose expert succeeds)."""
    val_episodes: int
    """Validation demonstrations (seeds from 900000): the policy's model selection."""
    detector_scenes: int
    """Scenes rendered for the detector's training images (a scene gives 1-3 images)."""
    detector_steps: int
    policy_steps: int
    eval_episodes: int
    """Closed-loop test episodes per condition (seeds from TEST_SEED_START)."""
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    detector_val_scenes: int = 300
    """Scenes of the detector's validation images (validation seeds from 950000)."""
    detector_network: NetworkConfig | None = None
    policy: PolicyConfig | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise InvalidInputError("a scale needs a name")
        for key in (
            "episodes",
            "val_episodes",
            "detector_scenes",
            "detector_steps",
            "policy_steps",
            "eval_episodes",
            "detector_val_scenes",
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"{key} must be an integer >= 1, got {value!r}")
        if not self.conditions:
            raise InvalidInputError("a scale needs at least one evaluation condition")
        for c in self.conditions:
            if c not in CONDITIONS:
                raise unknown("condition", c, CONDITIONS)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "episodes": self.episodes,
            "val_episodes": self.val_episodes,
            "detector_scenes": self.detector_scenes,
            "detector_val_scenes": self.detector_val_scenes,
            "detector_steps": self.detector_steps,
            "policy_steps": self.policy_steps,
            "eval_episodes": self.eval_episodes,
            "conditions": list(self.conditions),
            "detector_network": (
                None if self.detector_network is None else self.detector_network.to_dict()
            ),
            "policy": None if self.policy is None else asdict(self.policy),
        }


SHIPPED_RECIPE: Final[PolicyConfig] = PolicyConfig(
    controller_hidden=32, class_encoding="onehot", target="commands"
)
"""The model settings of the shipped policy (docs/model_card.md)."""
SHIPPED_STATE_NOISE: Final[tuple[float, float]] = (0.02, 0.002)
"""The shipped policy's TrainConfig (state_noise, state_noise_walk) in radians
(docs/policy.md): every pipeline run and table row trains with them, so rows compare."""

SHIPPED_LOSS_STEPS: Final[int] = 16
"""TrainConfig.loss_steps of every pipeline run and table row: the heads and losses at 16
random steps per sequence (and their successors), 2x faster training. On 100 validation
scenes it matched the all-steps recipe (seq 0.62 against 0.61; docs/policy.md); the
shipped policy itself was trained on all steps."""

SMALL: Final[ReproduceScale] = ReproduceScale(
    name="small",
    episodes=600,
    val_episodes=60,
    detector_scenes=1500,
    detector_steps=1200,
    policy_steps=3000,
    eval_episodes=50,
    conditions=("normal",),
    policy=SHIPPED_RECIPE,
)
"""The whole pipeline in about an hour on 2 cores (normal condition only)."""
MEDIUM: Final[ReproduceScale] = ReproduceScale(
    name="medium",
    episodes=4000,
    val_episodes=150,
    detector_scenes=6000,
    detector_steps=3000,
    policy_steps=12_000,
    eval_episodes=100,
    policy=SHIPPED_RECIPE,
)
"""The shipped policy's sizes (4000 demonstrations, 12000 steps), 100 episodes per condition:
for the tables on the shipped data and detector (`reproduce tableN --data TRAIN VAL
--detector PATH`); from scratch, the data and detector stages take several hours."""
PAPER: Final[ReproduceScale] = ReproduceScale(
    name="paper",
    episodes=5000,
    val_episodes=150,
    detector_scenes=6000,
    detector_steps=3500,
    policy_steps=20_000,
    eval_episodes=200,
    policy=SHIPPED_RECIPE,
)
"""The paper's Table 1: every condition, 200 episodes each."""
SCALES: Final[dict[str, ReproduceScale]] = {s.name: s for s in (SMALL, MEDIUM, PAPER)}


def check_scale(out: Path, scale: ReproduceScale) -> None:
    """Write DIR/reproduce.json, or refuse a DIR made with another scale."""
    path = out / "reproduce.json"
    want = {"version": REPRODUCE_VERSION, "scale": scale.to_dict()}
    if path.is_file():
        try:
            saved = json.loads(path.read_text())
            old = saved["scale"]
            old_name = old["name"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ReproduceError(f"{path} is damaged ({err}); use another --out") from err
        if old != want["scale"]:
            detail = "" if old_name != scale.name else f" ({old} vs {want['scale']})"
            hint = f"continue it with --scale {old_name} or " if old_name in SCALES else ""
            raise ReproduceError(
                f"{out} was made with scale {old_name!r}, not {scale.name!r}{detail}; "
                f"{hint}use another --out"
            )
        return
    if out.is_dir() and any(out.iterdir()):
        raise ReproduceError(
            f"--out {out} is not empty and holds no reproduce.json; refusing to write into it"
        )
    out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(want, indent=2))
    tmp.replace(path)
