"""Training-time noise: slightly wrong states for the controller, unfamiliar word vectors."""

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


def word_offsets(
    word_mask: torch.Tensor, table: torch.Tensor, scale: float, generator: torch.Generator
) -> torch.Tensor:
    """Gaussian offsets for the word vectors of a batch: (B, L) mask, (N, d) vector table ->
    (B, L, d), per dimension `scale` times the table's std over its words, zero on padding.

    A held-out synonym is a vector the sentence encoder never saw; trained on the
    vocabulary's exact vectors, the encoder may read any unfamiliar vector as a different
    sentence, filler words included (a held-out verb alone cost the pick 0.15-0.2). Shown
    every word a little off, it learns to read the neighbourhood of a word as the word.
    """
    if word_mask.ndim != 2 or table.ndim != 2:
        raise InvalidInputError(
            f"word_mask must be (B, L) and table (N, d), got {tuple(word_mask.shape)} and "
            f"{tuple(table.shape)}"
        )
    if not (scale >= 0.0):
        raise InvalidInputError(f"word noise scale must be >= 0, got {scale}")
    std = table.std(dim=0) if table.shape[0] > 1 else torch.ones(table.shape[1])  # (d,)
    b, length = word_mask.shape
    noise = torch.randn(b, length, table.shape[1], generator=generator)  # (B, L, d)
    return noise * (scale * std) * word_mask.unsqueeze(-1).to(noise.dtype)


def word_vectors(
    policy_words: Callable[[torch.Tensor], torch.Tensor], batch: dict[str, torch.Tensor]
) -> torch.Tensor:
    """The batch's word vectors (B, L, d), with the training offsets where the batch has them."""
    words = policy_words(batch[K.WORD_IDS])  # (B, L, d)
    if K.WORD_NOISE in batch:
        noise = batch[K.WORD_NOISE]
        if noise.shape != words.shape:
            raise InvalidInputError(
                f"word_noise {tuple(noise.shape)} must match the word vectors {tuple(words.shape)}"
            )
        words = words + noise
    return words
