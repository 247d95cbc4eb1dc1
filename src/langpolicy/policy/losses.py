"""The five losses of the paper: L = a_a L_a + a_t L_t + a_phi L_phi + a_w L_w + a_d L_d."""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from langpolicy.errors import InvalidInputError

Reduce = Callable[[torch.Tensor], tuple[torch.Tensor, int]]
"""count (a scalar) -> (its sum over every rank, the number of ranks)."""
_SHARDS: contextvars.ContextVar[Reduce | None] = contextvars.ContextVar("shards", default=None)


@contextlib.contextmanager
def sharded_batch(reduce: Reduce) -> Iterator[None]:
    """Inside the block this process holds one shard of the batch (data-parallel training):
    every mean below divides its local sum by (the count summed over ranks) / ranks, so that
    the ranks' gradients, averaged (DDP), are those of the whole batch's loss, however the
    masks and padding fall between shards. Every rank calls the same losses in the same
    order, so `reduce` (a collective) runs the same number of times on each."""
    token = _SHARDS.set(reduce)
    try:
        yield
    finally:
        _SHARDS.reset(token)


def _denominator(count: torch.Tensor, floor: float) -> torch.Tensor | None:
    """The sharded mean's divisor for a local `count`, or None outside sharded_batch()."""
    reduce = _SHARDS.get()
    if reduce is None:
        return None
    total, ranks = reduce(count.detach())
    return total.clamp(min=floor) / ranks


@dataclass(frozen=True)
class LossWeights:
    """The paper's alphas (section 3.5)."""

    attention: float = 1.0
    trajectory: float = 5.0
    phase: float = 1.0
    weights: float = 50.0
    delta: float = 14.0

    def __post_init__(self) -> None:
        for name in ("attention", "trajectory", "phase", "weights", "delta"):
            value = getattr(self, name)
            if not value >= 0:  # also refuses NaN
                raise InvalidInputError(f"loss weight {name} must be >= 0, got {value!r}")


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the entries where mask is True (mask broadcasts over the
    trailing dims of pred); a float mask weights the entries (a weighted mean)."""
    while mask.dim() < pred.dim():
        mask = mask.unsqueeze(-1)
    m = mask.expand_as(pred).to(pred.dtype)
    shared = _denominator(m.sum(), 1.0)
    return ((pred - target) ** 2 * m).sum() / (m.sum().clamp(min=1.0) if shared is None else shared)


def mean_mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """F.mse_loss (the mean over every entry), sharded as masked_mse is."""
    shared = _denominator(pred.new_tensor(float(pred.numel())), 1.0)
    if shared is None:
        return F.mse_loss(pred, target)
    return ((pred - target) ** 2).sum() / shared


def attention_loss(logits: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """L_a: cross-entropy of the attention over candidates (B, C) against the target slot
    (B,); samples whose target no candidate matched (label < 0) are masked."""
    valid = label >= 0
    shared = _denominator(valid.sum().to(logits.dtype), 1.0)  # before any branch: a collective
    if not bool(valid.any()):  # zero, still on the graph; padded slots hold -inf (-inf * 0: NaN)
        return logits.masked_fill(~torch.isfinite(logits), 0.0).sum() * 0.0
    safe = logits[valid].masked_fill(torch.isinf(logits[valid]), -1e9)
    if shared is None:
        return F.cross_entropy(safe, label[valid])
    return F.cross_entropy(safe, label[valid], reduction="sum") / shared


def sample_loss_steps(length: torch.Tensor, k: int, generator: torch.Generator) -> torch.Tensor:
    """K time steps per sequence, uniform over those with a successor (0 .. T_b - 2; 0 for
    a one-step sequence, whose weight is then 0): length (B,) -> (B, K) long."""
    if k < 1:
        raise InvalidInputError(f"k must be >= 1, got {k}")
    span = (length - 1).clamp(min=1).to(torch.float64).unsqueeze(1)  # (B, 1)
    u = torch.rand(length.shape[0], k, generator=generator, dtype=torch.float64)
    return (u * span).floor().long().clamp(max=(length - 2).clamp(min=0).unsqueeze(1))
