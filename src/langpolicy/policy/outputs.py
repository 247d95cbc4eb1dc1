"""What the model computes on a teacher-forced batch, before any loss (policy.losses)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

Decode = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""The motor primitive: (phases (..., Q), w (..., D * basis)) -> targets (..., Q, D)."""


@dataclass(frozen=True)
class ControlOutputs:
    """A controller's teacher-forced pass over a batch, at M steps of each sequence (every
    step, M = T; or the sampled steps, see `PolicyOutputs.steps`)."""

    next: torch.Tensor
    """(B, M, D) normalized: the target predicted to follow each step, r_{t+1}."""
    phi: torch.Tensor
    """(B, M): the phase phi_t."""
    delta: torch.Tensor | None = None
    """(B,): the phase progression per step, delta_phi; None where there is none."""
    w: torch.Tensor | None = None
    """(B, M, D * basis): the motor primitive's weights w_t; None where there is none."""


@dataclass(frozen=True)
class PolicyOutputs:
    """The semantic model's and the controller's outputs on one batch."""

    e: torch.Tensor
    """(B, E): the task embedding."""
    attention: torch.Tensor | None
    """(B, C): a over the candidates; None where the variant has none."""
    logits: torch.Tensor | None
    """(B, C): the attention's logits (padded slots -inf); None where there is nothing for
    L_a to supervise."""
    control: ControlOutputs
    steps: torch.Tensor | None = None
    """(B, 2K) long: the K sampled steps a of each sequence, then their successors a + 1,
    at which `control` was computed (batch key LOSS_STEPS); None: every step."""
