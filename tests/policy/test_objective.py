"""`losses.objective`, every term and the weighted sum, against a reference written here in
plain loops over sequences and steps from the paper's definitions (section 3.5): at every
step and at sampled steps (each sequence weighted (T_b - 1) / K), with the whole-trajectory
term, with variants lacking w, delta or the attention, and inside `sharded_batch`, where
each mean divides by the count summed over ranks over the number of ranks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from langpolicy.policy.losses import LossWeights, Targets, objective, sharded_batch
from langpolicy.policy.outputs import ControlOutputs, PolicyOutputs

D = 2  # trajectory dims
BASIS = 2  # the test's primitive: r(phi) = w[2d] + w[2d + 1] * phi, per dim d
WEIGHTS = LossWeights(attention=2.0, trajectory=3.0, phase=5.0, weights=7.0, delta=11.0)
"""Distinct alphas, so that a term weighted by another's alpha shows."""


def decode(phases: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """(..., Q), (..., D * BASIS) -> (..., Q, D): the `Decode` contract, leading dims equal."""
    assert phases.shape[:-1] == w.shape[:-1], (phases.shape, w.shape)
    w = w.reshape(*w.shape[:-1], D, BASIS)
    return w[..., None, :, 0] + w[..., None, :, 1] * phases[..., :, None]


def _batch(seed: int, lengths: list[int], labels: list[int], steps_k: int | None = None):  # type: ignore[no-untyped-def]
    """Random outputs and targets for sequences of `lengths` (padded to the longest)."""
    g = torch.Generator().manual_seed(seed)
    b, t_max = len(lengths), max(lengths)
    length = torch.tensor(lengths)
    mask = torch.arange(t_max)[None, :] < length[:, None]
    phi = torch.stack([torch.arange(t_max) / max(n - 1, 1) for n in lengths]).float()
    y = torch.randn(b, t_max, D, generator=g)
    if steps_k is None:
        steps, m = None, t_max
    else:
        a = torch.stack([torch.randint(0, max(n - 1, 1), (steps_k,), generator=g) for n in lengths])
        a = torch.minimum(a, (length - 2).clamp(min=0)[:, None])
        steps, m = torch.cat([a, a + 1], 1), 2 * steps_k
    control = ControlOutputs(
        next=torch.randn(b, m, D, generator=g),
        phi=torch.rand(b, m, generator=g),
        delta=torch.rand(b, generator=g) * 0.1,
        w=torch.randn(b, m, D * BASIS, generator=g),
    )
    logits = torch.randn(b, 4, generator=g)
    logits[:, 3] = -math.inf  # a padded candidate slot
    out = PolicyOutputs(
        e=torch.zeros(b, 3), attention=torch.softmax(logits, -1), logits=logits,
        control=control, steps=steps,
    )  # fmt: skip
    targets = Targets(y=y, phi=phi, mask=mask, length=length, label=torch.tensor(labels))
    return out, targets


def _mean(pairs: list[tuple[float, float]]) -> float:
    """sum(weight * value) / max(sum(weight), 1): the masked or weighted mean."""
    total = sum(w for w, _ in pairs)
    return sum(w * v for w, v in pairs) / max(total, 1.0)


def reference(out: PolicyOutputs, t: Targets, points: int) -> dict[str, float]:
    """Every term by the paper's definitions, one sequence and one step at a time."""
    c = out.control
    y, nxt, phi, w = (x.double().numpy() for x in (t.y, c.next, c.phi, c.w))
    lengths = t.length.tolist()
    rows = []  # (b, index in M of step a, index of a + 1, a, weight)
    if out.steps is None:
        rows = [(b, a, a + 1, a, 1.0) for b, n in enumerate(lengths) for a in range(n - 1)]
        phi_rows = [(b, j, j, 1.0) for b, n in enumerate(lengths) for j in range(n)]
    else:
        k = out.steps.shape[1] // 2
        s = out.steps.numpy()
        rows = [
            (b, j, k + j, int(s[b, j]), max(n - 1, 0) / k)
            for b, n in enumerate(lengths)
            for j in range(k)
        ]
        phi_rows = [
            (b, j, int(s[b, j]), max(n - 1, 0) / k)
            for b, n in enumerate(lengths)
            for j in range(2 * k)
        ]
    # L_t: the next target against y_{a+1}, every dim
    l_next = _mean(
        [(wt, (nxt[b, i, d] - y[b, a + 1, d]) ** 2) for b, i, _, a, wt in rows for d in range(D)]
    )
    # the whole trajectory: H(phi_j) w_i at P phases against y at round(phi_j (T - 1))
    grid = np.linspace(0.0, 1.0, points)
    whole = []
    traj_rows = [(b, i, wt) for b, i, _, _, wt in rows] if out.steps is not None else [
        (b, i, 1.0) for b, n in enumerate(lengths) for i in range(n)
    ]  # fmt: skip
    for b, i, wt in traj_rows:
        for p in grid:
            at = round(p * (lengths[b] - 1))
            for d in range(D):
                r = w[b, i, BASIS * d] + w[b, i, BASIS * d + 1] * p
                whole.append((wt, (r - y[b, at, d]) ** 2))
    # L_phi: phi against phi* = t / (T_b - 1) where phi was computed
    l_phi = _mean(
        [(wt, (phi[b, j] - at / max(lengths[b] - 1, 1)) ** 2) for b, j, at, wt in phi_rows]
    )
    # L_w: w_{a+1} against w_a
    l_w = _mean(
        [(wt, (w[b, j, f] - w[b, i, f]) ** 2) for b, i, j, _, wt in rows for f in range(w.shape[2])]
    )
    # L_Delta: delta_phi against 1 / (T_b - 1)
    delta = c.delta.double().numpy()
    l_delta = float(np.mean([(delta[b] - 1 / max(n - 1, 1)) ** 2 for b, n in enumerate(lengths)]))
    # L_a: cross-entropy of the labelled samples
    logits = out.logits.double().numpy()
    ce = []
    for b, a in enumerate(t.label.tolist()):
        if a >= 0:
            finite = logits[b][np.isfinite(logits[b])]
            ce.append(-(logits[b, a] - math.log(np.exp(finite).sum())))
    l_a = float(np.mean(ce)) if ce else 0.0
    l_traj = l_next + (_mean(whole) if points > 0 else 0.0)
    terms = {
        "attention": l_a, "trajectory": l_traj, "phase": l_phi, "weights": l_w, "delta": l_delta,
    }  # fmt: skip
    loss = sum(getattr(WEIGHTS, k) * v for k, v in terms.items())
    return {"loss": loss, **terms, "next_step": l_next}


CASES = [
    # lengths (padded to the longest), attention labels (-1: no candidate matched)
    ([5, 3, 4], [0, 2, -1]),
    ([4, 4], [1, 1]),
    ([6, 2, 5, 3], [-1, -1, 0, 2]),
    ([4, 1, 3], [0, 1, 2]),  # a one-step sequence: no pair, weight 0 when sampled
]


@pytest.mark.parametrize("lengths, labels", CASES)
@pytest.mark.parametrize("points", [0, 3, 5])
def test_every_step_objective_is_the_papers_five_terms(
    lengths: list[int], labels: list[int], points: int
) -> None:
    out, t = _batch(1, lengths, labels)
    loss, info = objective(out, t, WEIGHTS, decode if points else None, points)
    want = reference(out, t, points)
    for k, v in want.items():
        assert info[k] == pytest.approx(v, rel=1e-5, abs=1e-6), k
    assert loss.item() == pytest.approx(want["loss"], rel=1e-5)


@pytest.mark.parametrize("lengths, labels", CASES)
@pytest.mark.parametrize("k", [1, 3])
def test_sampled_steps_weigh_each_sequence_by_its_length(
    lengths: list[int], labels: list[int], k: int
) -> None:
    out, t = _batch(2, lengths, labels, steps_k=k)
    loss, info = objective(out, t, WEIGHTS, decode, 3)
    want = reference(out, t, 3)
    for name, v in want.items():
        assert info[name] == pytest.approx(v, rel=1e-5, abs=1e-6), name
    assert loss.item() == pytest.approx(want["loss"], rel=1e-5)


@pytest.mark.parametrize(
    "labels, want",
    [([0, 1, -1], 0.5), ([0, 2, 1], 1 / 3), ([-1, 2, -1], 0.0), ([0, -1, -1], 1.0)],
)
def test_the_attention_accuracy_counts_the_labelled_samples(labels: list[int], want: float) -> None:
    out, t = _batch(3, [4, 4, 4], labels)
    # the most attended candidate per row: 0, 0, 2 (the batch's largest is row 2's)
    attention = torch.tensor([[0.7, 0.2, 0.1, 0.0], [0.5, 0.3, 0.2, 0.0], [0.05, 0.05, 0.9, 0.0]])
    out = PolicyOutputs(out.e, attention, out.logits, out.control, out.steps)
    _, info = objective(out, t, WEIGHTS)
    assert info["attention_accuracy"] == pytest.approx(want)


def test_attention_without_logits_has_no_accuracy() -> None:
    out, t = _batch(3, [4, 4], [0, 1])
    out = PolicyOutputs(out.e, out.attention, None, out.control, out.steps)
    _, info = objective(out, t, WEIGHTS)
    assert info["attention"] == 0.0 and math.isnan(info["attention_accuracy"])


@pytest.mark.parametrize("points, whole", [(0, False), (1, True), (2, True)])
def test_the_whole_trajectory_term_needs_a_primitive_and_points_above_zero(
    points: int, whole: bool
) -> None:
    out, t = _batch(7, [5, 3], [0, 1])
    _, info = objective(out, t, WEIGHTS, decode, points)
    want = reference(out, t, points)
    assert info["trajectory"] == pytest.approx(want["trajectory"], rel=1e-5)
    assert (info["trajectory"] != pytest.approx(info["next_step"])) == whole
    _, default = objective(out, t, WEIGHTS, decode)  # points default to 0: no whole term
    assert default["trajectory"] == pytest.approx(default["next_step"])


def test_a_variant_without_w_delta_or_attention_has_only_its_terms() -> None:
    out, t = _batch(4, [5, 3], [0, 1])
    bare = PolicyOutputs(
        e=out.e, attention=None, logits=None,
        control=ControlOutputs(next=out.control.next, phi=out.control.phi), steps=None,
    )  # fmt: skip
    loss, info = objective(bare, t, WEIGHTS, decode, 3)  # no w: no whole-trajectory term
    want = reference(out, t, 0)
    assert set(info) == {"loss", "attention", "trajectory", "phase", "next_step",
                         "attention_accuracy"}  # fmt: skip
    assert info["attention"] == 0.0 and math.isnan(info["attention_accuracy"])
    assert info["trajectory"] == pytest.approx(want["next_step"], rel=1e-5)
    assert loss.item() == pytest.approx(
        WEIGHTS.trajectory * want["next_step"] + WEIGHTS.phase * want["phase"], rel=1e-5
    )


@pytest.mark.parametrize("factor, ranks", [(2.0, 2), (3.0, 2), (1.0, 1)])
def test_sharded_means_divide_by_the_count_over_ranks_per_rank(factor: float, ranks: int) -> None:
    """A reduce that reports `factor` x the local count over `ranks` ranks: every mean
    (except the attention's zero with no label) is the local one x ranks / factor."""
    out, t = _batch(5, [5, 3, 4], [0, 2, 1])
    _, plain = objective(out, t, WEIGHTS, decode, 3)
    calls: list[list[float]] = []

    def reduce(counts: torch.Tensor) -> tuple[torch.Tensor, int]:
        calls.append(counts.tolist())
        return counts * factor, ranks

    with sharded_batch(reduce):
        _, sharded = objective(out, t, WEIGHTS, decode, 3)
    scale = ranks / factor
    for k in ("attention", "trajectory", "phase", "weights", "delta", "next_step", "loss"):
        assert sharded[k] == pytest.approx(plain[k] * scale, rel=1e-5), k
    # one collective for all six means, in objective's order: next step (9 pairs x D),
    # whole trajectory (12 steps x 3 points x D), attention (3 labelled), phase (12 steps),
    # weights (9 pairs x D * BASIS), delta (3 sequences)
    pairs, steps = (5 - 1) + (3 - 1) + (4 - 1), 5 + 3 + 4
    assert calls == [[pairs * D, steps * 3 * D, 3, steps, pairs * D * BASIS, 3]]
    with sharded_batch(reduce):  # a second objective in the block: a second collective
        objective(out, t, WEIGHTS, decode, 3)
    assert len(calls) == 2 and calls[1] == calls[0]


def test_a_sharded_count_below_one_is_floored_at_one() -> None:
    out, t = _batch(6, [3, 3], [0, 1])
    with sharded_batch(lambda count: (count * 0.0 + 0.5, 1)):
        _, info = objective(out, t, WEIGHTS)
    want = reference(out, t, 0)
    # every divisor is max(0.5, 1) / 1 = 1: each mean is its plain sum
    sums = {
        "phase": want["phase"] * float(t.mask.sum()),
        "delta": want["delta"] * len(t.length),
        "attention": want["attention"] * 2,  # two labelled samples
    }
    for k, v in sums.items():
        assert info[k] == pytest.approx(v, rel=1e-5), k
