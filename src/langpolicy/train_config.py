"""TrainConfig: the policy training recipe, typed, with `key=value` overrides."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from langpolicy.errors import InvalidInputError
from langpolicy.overrides import coerce_override, split_override
from langpolicy.policy.augment import StateNoise
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.losses import LossWeights


@dataclass(frozen=True)
class TrainConfig:
    """Training recipe; every field can be overridden on the command line (--set k=v)."""

    steps: int = 20_000
    batch_size: int = 64
    lr: float = 1e-3
    """Adam; the paper used 1e-4 over ~200 epochs. The faster recipe: 1e-3, cosine decay."""
    lr_min_fraction: float = 0.05
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    eval_every: int = 500
    checkpoint_every: int = 500
    log_every: int = 50
    snapshot_every: int = 0
    """Also keep RUN/step-<N>.safetensors every N steps (0: only last and best), for a curve
    of closed-loop success against training time."""
    seed: int = 0
    threads: int = 1
    """torch intra-op threads; the GRU's small per-step ops run fastest on one (measured)."""
    budget_minutes: float = 0.0
    """Stop after this much wall-clock training (0: no limit); resumable like any stop."""
    candidates: str = "oracle"
    """Whose candidates the samples hold: "oracle" (ground truth) or a sidecar's name, e.g.
    "detector" (made by `langpolicy detector label`), to train on what the policy will see."""
    state_noise: float = 0.0
    """Std (rad) of a per-sequence joint offset added to the states the controller observes
    in training (targets stay the expert's; langpolicy.policy.augment). 0: off."""
    state_noise_walk: float = 0.0
    """Std (rad) of the per-step increments of a random walk added on top. 0: off."""
    word_noise: float = 0.0
    """Std of Gaussian offsets added in training to every word vector, per dimension as a
    share of the vocabulary's std (langpolicy.policy.augment.word_offsets). 0: off."""
    loss_steps: int = 0
    """Evaluate the heads and the per-step losses at this many random steps per sequence
    (and their successors) instead of at all of them (0: all): an unbiased, cheaper
    estimate of the same losses (LanguagePolicy._sampled_step_losses); the GRU still reads
    every step, and validation always uses every step."""
    init: str = ""
    """Fine-tune: start from this trained policy's weights instead of cfg.seed's (a policy
    file, or FILE#k for member k of an ensemble). The model keeps its config, vocabulary
    (MiniLM adds rows for new training words), normalizer and training sentences (the new
    ones are added); cfg.seed still orders the data. "": train from scratch."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)

    def __post_init__(self) -> None:
        StateNoise(self.state_noise, self.state_noise_walk)  # validates both
        if not (0.0 <= self.word_noise < 10.0):
            raise InvalidInputError(f"word_noise must be in [0, 10), got {self.word_noise}")
        if isinstance(self.loss_steps, bool) or self.loss_steps < 0:
            raise InvalidInputError(
                f"loss_steps must be an integer >= 0 (0: every step), got {self.loss_steps!r}"
            )
        for name in ("steps", "batch_size", "eval_every", "checkpoint_every", "log_every"):
            if getattr(self, name) < 1:
                raise InvalidInputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise InvalidInputError(f"lr must be > 0, got {self.lr}")
        if self.snapshot_every < 0:
            raise InvalidInputError(f"snapshot_every must be >= 0, got {self.snapshot_every}")

    def with_overrides(self, pairs: Sequence[str]) -> TrainConfig:
        """Apply `key=value` overrides; `policy.key=value` reaches the model config."""
        cfg = self
        for pair in pairs:
            key, raw = split_override(pair)
            if key.startswith("policy.loss."):
                cfg = replace(cfg, policy=replace(cfg.policy, loss=_loss_override(cfg, key, raw)))
                continue
            target = cfg.policy if key.startswith("policy.") else cfg
            name = key.removeprefix("policy.")
            valid = {f.name: f for f in fields(target)}
            if name not in valid or name in ("policy", "loss"):
                raise InvalidInputError(
                    f"unknown setting {key!r}; valid: {', '.join(sorted(valid))} "
                    f"(model settings take the prefix policy., loss weights policy.loss.)"
                )
            value = coerce_override(key, getattr(target, name), raw)
            if target is cfg.policy:
                cfg = replace(cfg, policy=replace(cfg.policy, **{name: value}))
            else:
                cfg = replace(cfg, **{name: value})
        return cfg

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _loss_override(cfg: TrainConfig, key: str, raw: str) -> LossWeights:
    """`policy.loss.NAME=VALUE`: one of the five loss weights (a_a, a_t, a_phi, a_w, a_delta)."""
    loss = cfg.policy.loss
    name = key.removeprefix("policy.loss.")
    valid = [f.name for f in fields(loss)]
    if name not in valid:
        raise InvalidInputError(f"unknown loss weight {key!r}; valid: {', '.join(valid)}")
    return replace(loss, **{name: coerce_override(key, getattr(loss, name), raw)})
