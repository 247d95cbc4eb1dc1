"""PolicyConfig: the model's shape and which variant (ours, a baseline, an ablation) it is."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Final

from langpolicy.errors import InvalidInputError
from langpolicy.policy.catalog import check_variant
from langpolicy.policy.losses import LossWeights

CLASS_ENCODINGS = ("index", "onehot")
TARGETS: Final[tuple[str, ...]] = ("states", "commands")
N_CLASSES = 23
DEFAULT_VARIANT = "ours"


@dataclass(frozen=True)
class PolicyConfig:
    """Model shape; defaults are the paper's sizes."""

    encoder: str = "minilm"
    sentence_dim: int = 32
    attention_dim: int = 64
    task_dim: int = 32
    raw_task: bool = False
    """Feed the controller [e', s] as the released code did, instead of e = ReLU(W[e', s])."""
    class_encoding: str = "index"
    """"index": f = [class / 22, box] as the paper; "onehot": [one-hot class (23), box]
    (a deviation: the attention no longer has to untangle colour, size and shape from one
    number)."""
    controller_hidden: int = 7
    mlp_width: int = 77
    n_basis: int = 11
    trajectory_points: int = 16
    """L_t also compares H(phi_j) w_t at this many phases over [0, 1] with the demonstration
    (the paper's whole-trajectory loss); 0 keeps only the next-step term."""
    gripper_smoothing: int = 9
    """Window (steps) of the moving average that smooths the binary gripper target."""
    target: str = "states"
    """What the trajectory H(phi) w is fitted to: "states" (the demonstration's recorded
    configurations r_{t+1}, as the paper) or "commands" (the expert's joint targets; the
    command sent after r_t sits at phi_{t+1}). Our servos lag their targets: a policy that
    commands the next recorded state falls behind its own plan in closed loop, while one
    fitted to the commands sends what moved the expert's arm."""
    detach_delta: bool = True
    """delta_phi is learnt from L_delta alone: it enters H(phi_t + delta_phi) w_t detached
    (a deviation). Trained through L_t as well, it settled at about half the demonstrations'
    1 / (T - 1) (measured on the validation pours), and the run-time phase floor counts on it.
    A loss without L_delta (a Table 2 ablation) keeps the paper's coupling."""
    phase_floor: float = 0.5
    """Run time only: phi_t >= phi_{t-1} + phase_floor * delta_phi (a deviation; see
    LanguagePolicy.act). 0 leaves the predicted phase as it is. 0.5 beat 1.0 on 100
    validation scenes with the shipped policy (seq 0.79 against 0.75, pick 0.96 against
    0.89): a full delta_phi a step hurries the pick when the arm runs late."""
    phase_ceiling: float = 0.0
    """Run time only: phi_t <= phi_{t-1} + phase_ceiling * delta_phi (a deviation; see
    LanguagePolicy.act); 0 leaves the phase free to jump. Near the top of a pour a tilted
    state looks like both the way up and the way back, and the predicted phase can race
    ahead there; an ensemble's mean then turns the cup back before the arm has reached the
    planned tilt. 2.5 lifted the shipped ensemble from seq 0.84 to 0.95 on 100 validation
    scenes; on one policy alone it did not help (0.78 against 0.79), hence the default."""
    snap_sentence: bool = False
    """Run time only (a deviation): when a sentence holds a word that no training sentence
    used, the controller reads e from the mean embedding s of the nearest training
    sentences (cosine over s; the policy's sentence bank, `policy/sentence_bank.py`)
    instead of the sentence's own; the attention keeps its own s. A new word moves s off
    what the controller was trained on, which spoils the motion even when the attention
    picks the right object."""
    commit_attention: bool = False
    """Run time only (a deviation): the task embedding reads the most attended candidate
    alone, e' = f_argmax instead of e' = sum_i a_i f_i (an ensemble commits every member to
    the candidate of their mean attention). Training makes the attention nearly one-hot; a
    word it never met can split it (0.6 / 0.4 over two cups), and the blend of two boxes is a
    place where no object stands. The attention reported stays the soft one."""
    loss: LossWeights = field(default_factory=LossWeights)
    variant: str = DEFAULT_VARIANT
    """Which model this config builds: a name of langpolicy.policy.variants.VARIANTS ("ours":
    the paper's model; the baselines and ablations of Tables 1-2). A checkpoint saved before
    the field existed loads as "ours"."""

    def __post_init__(self) -> None:
        for name in (
            "sentence_dim",
            "attention_dim",
            "task_dim",
            "controller_hidden",
            "mlp_width",
            "n_basis",
        ):
            if getattr(self, name) < 1:
                raise InvalidInputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.trajectory_points < 0:
            raise InvalidInputError(f"trajectory_points must be >= 0, got {self.trajectory_points}")
        if not 0.0 <= self.phase_floor <= 2.0:
            raise InvalidInputError(f"phase_floor must be in [0, 2], got {self.phase_floor}")
        if self.phase_ceiling != 0.0 and not self.phase_floor <= self.phase_ceiling <= 10.0:
            raise InvalidInputError(
                f"phase_ceiling must be 0 (off) or in [phase_floor, 10] = "
                f"[{self.phase_floor}, 10], got {self.phase_ceiling}"
            )
        if self.target not in TARGETS:
            raise InvalidInputError(f"target must be one of {TARGETS}, got {self.target!r}")
        if self.class_encoding not in CLASS_ENCODINGS:
            raise InvalidInputError(
                f"class_encoding must be one of {CLASS_ENCODINGS}, got {self.class_encoding!r}"
            )
        if self.gripper_smoothing < 1 or self.gripper_smoothing % 2 == 0:
            raise InvalidInputError(
                f"gripper_smoothing must be an odd number >= 1, got {self.gripper_smoothing}"
            )
        check_variant(self)

    @property
    def semantic_settings(self) -> list[str]:
        """The run-time settings that are on and need the paper's semantic model."""
        return [k for k in ("snap_sentence", "commit_attention") if getattr(self, k)]

    @property
    def feature_dim(self) -> int:
        """What one candidate becomes after the class encoding: 5 or 23 + 4."""
        return 5 if self.class_encoding == "index" else N_CLASSES + 4

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyConfig:
        d = dict(d)
        d["loss"] = LossWeights(**d.get("loss", {}))
        return cls(**d)
