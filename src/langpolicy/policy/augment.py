"""Training augmentations: slightly wrong states for the controller, unfamiliar words for
the sentence encoder."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from langpolicy.constants import N_JOINTS
from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.base import smooth_gripper


@dataclass(frozen=True)
class StateNoise:
    """Per-sequence joint offsets plus a random walk (radians); the gripper is left alone.

    Closed loop, a policy trained only on the expert's own states meets states a little off
    them, and one that learnt to copy its input (during the pour the base joint stands
    still, so "command = current state" fits the data) has nothing to pull it back.
    Perturbing the states the controller *observes*, while the targets stay the expert's,
    teaches it to head for where the task says instead (as DART's injected noise does,
    without re-running the expert).
    """

    offset: float = 0.0
    """Std of one constant offset per sequence and joint."""
    walk: float = 0.0
    """Std of the random walk's per-step increments (its std after n steps: walk * sqrt(n))."""

    def __post_init__(self) -> None:
        for name in ("offset", "walk"):
            v = getattr(self, name)
            if not (v >= 0.0 and v < 1.0):
                raise InvalidInputError(f"state noise {name} must be in [0, 1) rad, got {v}")

    @property
    def active(self) -> bool:
        return self.offset > 0.0 or self.walk > 0.0


def perturb_states(
    states: torch.Tensor, noise: StateNoise, generator: torch.Generator
) -> torch.Tensor:
    """(B, T, 7) raw states -> perturbed copy (joints only; the first step's offset is the
    sequence's offset, the walk starts at zero)."""
    if states.ndim != 3 or states.shape[-1] <= N_JOINTS:
        raise InvalidInputError(f"states must be (B, T, 7), got {tuple(states.shape)}")
    b, t, _ = states.shape
    out = states.clone()
    offset = noise.offset * torch.randn(b, 1, N_JOINTS, generator=generator)  # (B, 1, 6)
    steps = noise.walk * torch.randn(b, t, N_JOINTS, generator=generator)  # (B, T, 6)
    steps[:, 0] = 0.0
    out[..., :N_JOINTS] += offset + torch.cumsum(steps, dim=1)
    return out


def observed_states(
    batch: dict[str, torch.Tensor],
    r: torch.Tensor,
    normalizer: Callable[[torch.Tensor], torch.Tensor],
    gripper_smoothing: int,
) -> torch.Tensor:
    """The normalized states the controller is given: the batch's OBSERVED_STATES where
    training perturbed them (normalized and smoothed as the states are), else `r`, the
    normalized STATES. (B, T, 7)."""
    if K.OBSERVED_STATES not in batch:
        return r
    obs = batch[K.OBSERVED_STATES]
    if obs.shape != batch[K.STATES].shape:
        raise InvalidInputError(
            f"observed_states {tuple(obs.shape)} must match states {tuple(batch[K.STATES].shape)}"
        )
    return normalizer(smooth_gripper(obs, gripper_smoothing))


def draw_word_swaps(
    word_ids: torch.Tensor, table: torch.Tensor, p: float, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Word-swap augmentation: each real word (id > 0) is, with probability p, shown as an
    unfamiliar word instead: a vector drawn from a Gaussian with the mean and covariance of
    the table's rows (1..V), so it looks like a word vector but is none the model knows.

    word_ids (B, L) long, table (V + 1, d) -> (swap mask (B, L) bool, vectors (B, L, d)).
    Held-out synonyms reach the policy as such vectors; seeing some in training, where the
    labels do not change, teaches the sentence encoder and the controller to shrug them off
    where the rest of the sentence says what to do.
    """
    if not 0.0 <= p < 1.0:
        raise InvalidInputError(f"word swap probability must be in [0, 1), got {p}")
    rows = table[1:]  # (V, d)
    mean = rows.mean(0)
    centred = (rows - mean) / max(rows.shape[0] - 1, 1) ** 0.5  # (V, d): cov = c^T c
    b, n = word_ids.shape
    swap = (torch.rand(b, n, generator=generator) < p) & (word_ids > 0)
    z = torch.randn(b, n, rows.shape[0], generator=generator)  # (B, L, V)
    return swap, mean + z @ centred


def swapped_words(batch: dict[str, torch.Tensor], words: torch.Tensor) -> torch.Tensor:
    """The word vectors the sentence encoder is given: `words` (B, L, d) with the batch's
    WORD_SWAP vectors where WORD_SWAP_MASK is set (training), else unchanged."""
    if K.WORD_SWAP_MASK not in batch:
        return words
    mask = batch[K.WORD_SWAP_MASK]
    vectors = batch[K.WORD_SWAP]
    if vectors.shape != words.shape or mask.shape != words.shape[:2]:
        raise InvalidInputError(
            f"word swaps {tuple(vectors.shape)} / mask {tuple(mask.shape)} must match the "
            f"word vectors {tuple(words.shape)}"
        )
    return torch.where(mask.unsqueeze(-1), vectors.to(words.dtype), words)
