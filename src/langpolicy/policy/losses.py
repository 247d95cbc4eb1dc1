"""The objective: the paper's five losses (section 3.5), every step or sampled steps.

    L = alpha_a L_a + alpha_t L_t + alpha_phi L_phi + alpha_w L_w + alpha_Delta L_Delta

`objective(outputs, targets, weights, trajectory)` is the one place they are computed (ours,
its loss ablations, FF-attention, FF-step and the recurrent baselines); a term a model has
no output for (no primitive weights: no L_w; no delta_phi: no L_Delta; no attention: L_a
is 0) is left out of the sum and of the info dict.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from langpolicy.errors import InvalidInputError
from langpolicy.policy.outputs import Decode, PolicyOutputs

Reduce = Callable[[torch.Tensor], tuple[torch.Tensor, int]]
"""counts (K,) -> (their sums over every rank (K,), the number of ranks)."""


@dataclass
class _Shard:
    """The sharded means' divisors for one objective(): first `counts` gathers each mean's
    local count in call order; after the one reduce, `divisors` gives them out in that order."""

    reduce: Reduce
    counts: list[torch.Tensor] = field(default_factory=list)
    floors: list[float] = field(default_factory=list)
    divisors: Iterator[torch.Tensor] | None = None


_SHARDS: contextvars.ContextVar[_Shard | None] = contextvars.ContextVar("shards", default=None)


@contextlib.contextmanager
def sharded_batch(reduce: Reduce) -> Iterator[None]:
    """Inside the block this process holds one shard of the batch (data-parallel training):
    every mean below divides its local sum by (the count summed over ranks) / ranks, so that
    the ranks' gradients, averaged (DDP), are those of the whole batch's loss, however the
    masks and padding fall between shards. objective() learns every mean's count in a
    first pass without gradients and sums them over the ranks in one call of `reduce` (a
    collective; every rank calls it once per objective), because each collective is a point
    where the ranks wait for each other."""
    token = _SHARDS.set(_Shard(reduce))
    try:
        yield
    finally:
        _SHARDS.reset(token)


def _denominator(count: torch.Tensor, floor: float) -> torch.Tensor | None:
    """The sharded mean's divisor for a local `count`, or None outside sharded_batch(). In
    the counting pass it records the count and divides by the local one."""
    shard = _SHARDS.get()
    if shard is None:
        return None
    if shard.divisors is None:
        shard.counts.append(count.detach().reshape(()))
        shard.floors.append(floor)
        return count.detach().clamp(min=floor)
    return next(shard.divisors)


def _sharded(
    run: Callable[[], tuple[torch.Tensor, dict[str, float]]],
) -> tuple[torch.Tensor, dict[str, float]]:
    """run() (an objective) inside sharded_batch(): a first pass without gradients gathers
    every mean's local count, one reduce sums them over the ranks, and the second pass
    divides by them (every objective has means, so there is always a count)."""
    shard = _SHARDS.get()
    if shard is None or shard.divisors is not None:
        return run()
    with torch.no_grad():
        run()
    totals, ranks = shard.reduce(torch.stack(shard.counts))
    floors = torch.tensor(shard.floors, dtype=totals.dtype)
    shard.divisors = iter(torch.maximum(totals, floors) / ranks)
    try:
        return run()
    finally:
        shard.counts, shard.floors, shard.divisors = [], [], None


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


@dataclass(frozen=True)
class Targets:
    """What a batch says the model should output (normalized units)."""

    y: torch.Tensor
    """(B, T, D): the trajectory the primitive fits, indexed like the states: y_t sits at
    phi_t, so y_{t+1} is what step t should send (config.target)."""
    phi: torch.Tensor
    """(B, T): phi*_t = t / (T_b - 1) (policy.phase.phase_targets)."""
    mask: torch.Tensor
    """(B, T) bool: real steps (False: padding)."""
    length: torch.Tensor
    """(B,) long: T_b."""
    label: torch.Tensor
    """(B,) long: the attention's target slot a* (-1: no candidate matched)."""


@dataclass(frozen=True)
class _Pairs:
    """Where the step terms are taken: at each of M steps and its successor."""

    now: slice  # the steps t among control's M
    after: slice  # their successors t + 1
    y_next: torch.Tensor  # (B, M', D): y_{t+1}
    weight: torch.Tensor  # (B, M'): a mask, or the sampled steps' weights
    phi_target: torch.Tensor  # (B, M): phi* where control's phi was computed
    phi_weight: torch.Tensor  # (B, M)
    w_weight: torch.Tensor  # (B, M_w) for the whole-trajectory term over w[:, traj]
    traj: slice


def _pairs(out: PolicyOutputs, t: Targets) -> _Pairs:
    """Every step: pairs (t, t + 1) for t < T - 1, masked. Sampled steps (out.steps = [a,
    a + 1], (B, 2K)): the K pairs, each sequence's weighted (T_b - 1) / K so that every
    loss estimates its every-step masked mean, in which a sequence counts by its length."""
    if out.steps is None:
        step_mask = t.mask[:, 1:]  # a next target exists
        return _Pairs(
            slice(None, -1), slice(1, None), t.y[:, 1:], step_mask, t.phi, t.mask, t.mask,
            slice(None),
        )  # fmt: skip
    k = out.steps.shape[1] // 2
    share = ((t.length.to(t.y.dtype) - 1).clamp(min=0) / k).unsqueeze(1).expand(-1, k)
    after = out.steps[:, k:].unsqueeze(-1).expand(-1, -1, t.y.shape[-1])
    return _Pairs(
        slice(None, k), slice(k, None), torch.gather(t.y, 1, after), share,
        torch.gather(t.phi, 1, out.steps), torch.cat([share, share], 1), share, slice(None, k),
    )  # fmt: skip


def whole_trajectory_loss(
    y: torch.Tensor,
    w: torch.Tensor,
    weight: torch.Tensor,
    length: torch.Tensor,
    points: int,
    trajectory: Decode,
) -> torch.Tensor:
    """The paper's L_t = MSE(R, R*) over the whole trajectory R = [r_{phi=0}, ..., r_{phi=1}]:
    H(phi_j) w_t at `points` phases phi_j over [0, 1] against the demonstration y at those
    phases, for every step t kept (weight (B, M) over w (B, M, D * basis))."""
    grid = torch.linspace(0.0, 1.0, points, device=y.device)  # (P,)
    idx = (grid.unsqueeze(0) * (length - 1).unsqueeze(1)).round().long()  # (B, P)
    target = torch.gather(y, 1, idx.unsqueeze(-1).expand(-1, -1, y.shape[-1]))  # (B, P, D)
    pred = trajectory(grid.expand(*w.shape[:2], points), w)  # (B, M, P, D)
    return masked_mse(pred, target.unsqueeze(1).expand_as(pred), weight)


def attention_accuracy(attn: torch.Tensor, label: torch.Tensor) -> float:
    """Share of samples whose most attended candidate is the target (label < 0 masked)."""
    valid = label >= 0
    if not bool(valid.any()):
        return float("nan")
    return float((attn.argmax(-1) == label)[valid].float().mean().detach())


def objective(
    out: PolicyOutputs,
    t: Targets,
    weights: LossWeights,
    trajectory: Decode | None = None,
    points: int = 0,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The weighted sum L and every term by name ("loss", "attention", "trajectory",
    "next_step", "phase", ["weights",] ["delta",] "attention_accuracy"). `trajectory`
    with `points` > 0 adds the whole-trajectory term to L_t. Inside sharded_batch() the
    means divide by the counts summed over the ranks (one collective)."""
    return _sharded(lambda: _objective(out, t, weights, trajectory, points))


def _objective(
    out: PolicyOutputs,
    t: Targets,
    weights: LossWeights,
    trajectory: Decode | None,
    points: int,
) -> tuple[torch.Tensor, dict[str, float]]:
    c, p = out.control, _pairs(out, t)
    # L_t = MSE(r_{t+1}, r*_{t+1}) (+ MSE(R, R*) over the whole trajectory)
    l_next = masked_mse(c.next[:, p.now], p.y_next, p.weight)
    l_traj = l_next
    if c.w is not None and trajectory is not None and points > 0:
        w = c.w[:, p.traj]
        l_traj = l_next + whole_trajectory_loss(t.y, w, p.w_weight, t.length, points, trajectory)
    terms = {"attention": t.y.new_zeros(()), "trajectory": l_traj}
    if out.logits is not None:  # L_a = -sum_i a*_i log a_i
        terms["attention"] = attention_loss(out.logits, t.label)
    terms["phase"] = masked_mse(c.phi, p.phi_target, p.phi_weight)  # L_phi = MSE(phi, phi*)
    if c.w is not None:  # L_w = MSE(W_t, W_{t+1})
        terms["weights"] = masked_mse(c.w[:, p.after], c.w[:, p.now], p.weight)
    if c.delta is not None:  # L_Delta = MSE(delta_phi, delta_phi*), delta* = 1 / (T - 1)
        terms["delta"] = mean_mse(c.delta, 1.0 / (t.length.to(t.y.dtype) - 1).clamp(min=1))
    loss = sum((getattr(weights, k) * v for k, v in terms.items()), t.y.new_zeros(()))
    info = {"loss": float(loss.detach()), **{k: float(v.detach()) for k, v in terms.items()}}
    info["next_step"] = float(l_next.detach())
    info["attention_accuracy"] = float("nan")
    if out.logits is not None and out.attention is not None:
        info["attention_accuracy"] = attention_accuracy(out.attention, t.label)
    return loss, info
