"""The paper's loss weights and the loss functions, on hand-computed cases."""

from __future__ import annotations

import math

import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.policy.losses import LossWeights, attention_loss, masked_mse, sample_loss_steps


def test_the_weights_are_the_papers_alphas() -> None:
    # section 3.5: alpha_a = 1, alpha_t = 5, alpha_phi = 1, alpha_w = 50, alpha_Delta = 14
    w = LossWeights()
    assert (w.attention, w.trajectory, w.phase, w.weights, w.delta) == (1.0, 5.0, 1.0, 50.0, 14.0)


@pytest.mark.parametrize("name", ["attention", "trajectory", "phase", "weights", "delta"])
def test_a_weight_below_zero_or_nan_is_refused_and_zero_is_allowed(name: str) -> None:
    assert getattr(LossWeights(**{name: 0.0}), name) == 0.0
    for bad in (-1e-9, math.nan):
        with pytest.raises(InvalidInputError, match=f"loss weight {name} must be >= 0"):
            LossWeights(**{name: bad})


def test_masked_mse_averages_the_squared_error_over_the_masked_entries() -> None:
    pred = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    target = torch.zeros(3, 2)
    mask = torch.tensor([True, False, True])  # broadcast over the last dim
    assert masked_mse(pred, target, mask).item() == pytest.approx((1 + 4 + 25 + 36) / 4)
    weights = torch.tensor([1.0, 0.0, 3.0])  # a weighted mean
    want = (1 * (1 + 4) + 3 * (25 + 36)) / (1 * 2 + 3 * 2)
    assert masked_mse(pred, target, weights).item() == pytest.approx(want)
    full = torch.ones(3, 2, dtype=torch.bool)
    assert masked_mse(pred, target, full).item() == pytest.approx(91 / 6)


def test_masked_mse_of_an_empty_mask_is_zero_not_nan() -> None:
    pred, target = torch.ones(2, 3), torch.zeros(2, 3)
    assert masked_mse(pred, target, torch.zeros(2, dtype=torch.bool)).item() == 0.0
    # a mask summing to less than one entry is still divided by one (the clamp), not by it
    half = torch.tensor([0.25, 0.0])
    assert masked_mse(pred, target, half).item() == pytest.approx(0.75)


def test_attention_loss_is_the_cross_entropy_of_the_labelled_samples() -> None:
    logits = torch.tensor([[2.0, 0.0, -math.inf], [0.0, 0.0, 0.0], [5.0, 1.0, 1.0]])
    label = torch.tensor([0, 2, -1])  # the third: no candidate matched, masked out
    # by hand: -log(e^2 / (e^2 + 1)) and -log(1/3), averaged over the two labelled rows
    want = (-math.log(math.e**2 / (math.e**2 + 1)) + math.log(3)) / 2
    assert attention_loss(logits, label).item() == pytest.approx(want, abs=1e-6)
    loss = attention_loss(logits, torch.tensor([-1, -1, -1]))
    assert loss.item() == 0.0 and not torch.isnan(loss)


def test_a_padded_slot_as_label_costs_much_but_stays_finite() -> None:
    logits = torch.tensor([[0.0, -math.inf]], requires_grad=True)
    loss = attention_loss(logits, torch.tensor([1]))
    assert math.isfinite(loss.item()) and loss.item() > 1e8  # -inf became -1e9
    loss.backward()
    assert logits.grad is not None and torch.isfinite(logits.grad).all()


def test_loss_steps_are_uniform_over_the_steps_with_a_successor() -> None:
    gen = torch.Generator().manual_seed(0)
    length = torch.tensor([5, 2, 1, 3])
    steps = sample_loss_steps(length, 4000, gen)
    assert steps.shape == (4, 4000) and steps.dtype == torch.long
    assert set(steps[0].tolist()) == {0, 1, 2, 3}  # 0 .. T - 2
    assert set(steps[1].tolist()) == {0}
    assert set(steps[2].tolist()) == {0}  # a one-step sequence: step 0 (its weight is 0)
    assert set(steps[3].tolist()) == {0, 1}
    counts = torch.bincount(steps[0], minlength=4).float() / 4000
    assert torch.all((counts - 0.25).abs() < 0.03)  # uniform (seeded: deterministic)
    for bad in (0, -1):
        with pytest.raises(InvalidInputError, match="k must be >= 1"):
            sample_loss_steps(length, bad, gen)
    assert sample_loss_steps(length, 1, gen).shape == (4, 1)


def test_a_batch_whose_targets_no_candidate_matched_trains_on_the_other_losses() -> None:
    """Every label -1 (the detector missed each target) and padded slots at -inf: the
    attention loss is 0 and the total stays finite, gradients too (it was NaN)."""
    from .conftest import make_batch, make_policy

    policy, batch = make_policy(), make_batch(b=2, t=10)
    batch["attention_label"] = torch.full_like(batch["attention_label"], -1)
    loss, info = policy(batch)
    assert math.isfinite(loss.item()) and info["attention"] == 0.0
    loss.backward()
    grads = [p.grad for p in policy.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    logits = torch.tensor([[1.0, -math.inf]], requires_grad=True)
    zero = attention_loss(logits, torch.tensor([-1]))
    zero.backward()
    assert zero.item() == 0.0 and logits.grad is not None and logits.grad.tolist() == [[0.0, 0.0]]


def test_masked_mse_of_the_difference_in_the_predictions_dtype() -> None:
    pred = torch.tensor([[1.0, 2.0]])
    target = torch.tensor([[3.0, -1.0]])  # errors 2 and 3
    mask = torch.tensor([True])
    assert masked_mse(pred, target, mask).item() == pytest.approx((4 + 9) / 2)
    weights = torch.tensor([2.0], dtype=torch.float64)
    out = masked_mse(pred, target, weights)
    assert out.dtype == torch.float32 and out.item() == pytest.approx((4 + 9) / 2)


def test_loss_steps_come_from_the_given_generator_and_differ_between_sequences() -> None:
    length = torch.tensor([50, 50, 50])
    a = sample_loss_steps(length, 8, torch.Generator().manual_seed(3))
    torch.manual_seed(123)  # the global generator is not the one used
    b = sample_loss_steps(length, 8, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    assert not torch.equal(a[0], a[1]) and not torch.equal(a[1], a[2])  # a draw per sequence


def test_loss_steps_are_the_floor_of_a_float64_uniform_draw_times_the_span() -> None:
    """The documented draw, computed here from the same generator: a = floor(u (T_b - 1))
    with u ~ U[0, 1) in float64, one row per sequence."""
    length = torch.tensor([9, 40, 3])
    got = sample_loss_steps(length, 5, torch.Generator().manual_seed(8))
    u = torch.rand(3, 5, generator=torch.Generator().manual_seed(8), dtype=torch.float64)
    want = [
        [math.floor(u[b, j].item() * (n - 1)) for j in range(5)] for b, n in enumerate([9, 40, 3])
    ]
    assert got.tolist() == want
