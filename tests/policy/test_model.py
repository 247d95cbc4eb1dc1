"""The policy's interfaces, masks, gradients, overfitting and O(1) inference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.model import LanguagePolicy, smooth_gripper

from .conftest import make_batch, make_policy


def test_forward_returns_a_scalar_loss_and_every_named_loss(
    policy: LanguagePolicy, batch: dict[str, torch.Tensor]
) -> None:
    loss, info = policy(batch)
    assert loss.shape == ()
    for key in ("attention", "trajectory", "phase", "weights", "delta", "attention_accuracy"):
        assert np.isfinite(info[key])


def test_shapes_at_every_interface(policy: LanguagePolicy, batch: dict[str, torch.Tensor]) -> None:
    words = policy.words(batch[K.WORD_IDS])
    assert words.shape == (4, 15, 16)
    e, a, logits = policy.semantic(
        words, batch[K.WORD_MASK], batch[K.FEATURES], batch[K.CANDIDATE_MASK]
    )
    assert e.shape == (4, 32) and a.shape == (4, 6) and logits.shape == (4, 6)
    out = policy.controller(policy.normalizer(batch[K.STATES]), e)
    assert out.w is not None and out.delta is not None
    assert out.next.shape == (4, 30, 7) and out.w.shape == (4, 30, 77)
    assert out.phi.shape == (4, 30) and out.delta.shape == (4,)
    assert ((out.phi >= 0) & (out.phi <= 1)).all()


def test_padded_candidate_slots_get_exactly_zero_attention(
    policy: LanguagePolicy, batch: dict[str, torch.Tensor]
) -> None:
    words = policy.words(batch[K.WORD_IDS])
    _, a, _ = policy.semantic(words, batch[K.WORD_MASK], batch[K.FEATURES], batch[K.CANDIDATE_MASK])
    assert torch.all(a[~batch[K.CANDIDATE_MASK]] == 0)
    torch.testing.assert_close(a.sum(-1), torch.ones(4))


def test_gradients_reach_every_trainable_parameter(
    policy: LanguagePolicy, batch: dict[str, torch.Tensor]
) -> None:
    loss, _ = policy(batch)
    loss.backward()
    missing = [
        n
        for n, p in policy.named_parameters()
        if p.requires_grad and (p.grad is None or not torch.any(p.grad != 0))
    ]
    assert missing == []


def test_a_tiny_model_overfits_a_handful_of_demonstrations() -> None:
    policy = make_policy(seed=1, controller_hidden=16)
    batch = make_batch(b=4, t=30, seed=3)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)
    _, first = policy(batch)
    for _ in range(400):
        loss, info = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert info["next_step"] < 0.05 * first["next_step"]
    assert info["next_step"] < 2e-3  # normalized units: ~2% of the range per step
    assert info["attention_accuracy"] == 1.0


def test_step_by_step_inference_matches_the_teacher_forced_pass() -> None:
    policy = make_policy(seed=2)
    policy.eval()
    batch = make_batch(b=1, t=12, seed=5)
    r = policy.normalizer(batch[K.STATES])
    words = policy.words(batch[K.WORD_IDS])
    e, _, _ = policy.semantic(words, batch[K.WORD_MASK], batch[K.FEATURES], batch[K.CANDIDATE_MASK])
    seq = policy.controller(r, e)
    assert seq.w is not None
    hidden = policy.controller.initial_hidden(r[:, 0])
    for t in range(12):
        w, phi, hidden = policy.controller.cell(r[:, t], hidden, e)
        torch.testing.assert_close(w, seq.w[:, t], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(phi, seq.phi[:, t], atol=1e-5, rtol=1e-5)


def test_reset_and_act_return_target_attention_phase_and_future(policy: LanguagePolicy) -> None:
    features = np.random.default_rng(0).random((6, 5)).astype(np.float32)
    mask = np.array([True, True, True, False, False, False])
    attn = policy.reset(features, mask, "pick up the red cup", np.zeros(7))
    assert attn.shape == (6,) and np.all(attn[3:] == 0)
    out = policy.act(np.zeros(7))
    assert out.target.shape == (7,) and out.trajectory.shape == (20, 7)
    assert 0.0 <= out.phi <= 1.0


def test_smoothing_leaves_joints_alone_and_ramps_the_gripper() -> None:
    s = torch.zeros(1, 20, 7)
    s[0, 10:, 6] = 1.0
    s[0, :, 0] = torch.arange(20.0)
    out = smooth_gripper(s, 5)
    torch.testing.assert_close(out[..., :6], s[..., :6])
    g = out[0, :, 6]
    assert g[7] == 0 and 0 < g[9] < 1 and g[12] == 1
    assert torch.all(g[1:] >= g[:-1])


def test_onehot_class_encoding_feeds_23_class_dims_and_the_box() -> None:
    policy = make_policy(seed=0, class_encoding="onehot")
    f = torch.zeros(1, 3, 5)
    f[0, 0] = torch.tensor([0.0, 0.1, 0.2, 0.3, 0.4])  # cup-red (class 0)
    f[0, 1] = torch.tensor([22 / 22, 0.5, 0.5, 0.6, 0.6])  # the last class
    enc = policy.encode_features(f)
    assert enc.shape == (1, 3, 27)
    assert enc[0, 0, 0] == 1 and enc[0, 1, 22] == 1 and enc[0, 2].abs().sum() == 0
    torch.testing.assert_close(enc[0, :, 23:], f[0, :, 1:])
    loss, _ = policy(make_batch())
    assert torch.isfinite(loss)


def test_inference_phase_never_stalls_on_a_constant_state(policy: LanguagePolicy) -> None:
    features = np.random.default_rng(1).random((6, 5)).astype(np.float32)
    policy.reset(features, np.ones(6, dtype=bool), "pour it all", np.zeros(7))
    phis = [policy.act(np.zeros(7)).phi for _ in range(30)]  # the robot does not move
    steps = np.diff(phis)
    assert np.all(steps > 0)  # at least phase_floor * delta_phi per step


def test_delta_phi_learns_from_its_own_loss_only_when_detached() -> None:
    from langpolicy.policy.losses import LossWeights

    batch = make_batch()
    only_traj = LossWeights(attention=0.0, trajectory=1.0, phase=0.0, weights=0.0, delta=0.0)
    for detach, reached in ((True, False), (False, True)):
        policy = make_policy(detach_delta=detach)
        policy.loss_weights = only_traj
        policy.controller.detach_delta = detach  # as built with an L_delta term present
        loss, _ = policy(batch)
        loss.backward()
        grads = [p.grad for p in policy.controller.f_delta.parameters()]
        got = any(g is not None and float(g.abs().sum()) > 0 for g in grads)
        assert got == reached, f"detach_delta={detach}: L_t reached f_delta: {got}"


def test_the_phase_floor_comes_from_the_config() -> None:
    from langpolicy.policy.controller import DELTA_SCALE

    features = np.random.default_rng(1).random((6, 5)).astype(np.float32)
    for floor in (0.0, 1.0):
        policy = make_policy(phase_floor=floor)
        assert policy.phase_floor == floor
        policy.reset(features, np.ones(6, dtype=bool), "pour it all", np.zeros(7))
        e = policy.runtime.current().e
        with torch.no_grad():
            delta = float(DELTA_SCALE * torch.sigmoid(policy.controller.f_delta(e)))
        steps = np.diff([policy.act(np.zeros(7)).phi for _ in range(10)])  # (9,)
        if floor == 1.0:  # at least one delta_phi per step
            assert np.all(steps >= delta * (1 - 1e-4))
        else:  # an untrained phase on a still robot moves less than that
            assert np.any(steps < delta * 0.5)


def test_a_phase_ceiling_bounds_every_step_and_zero_leaves_the_phase_free() -> None:
    from langpolicy.policy.controller import DELTA_SCALE

    features = np.random.default_rng(1).random((6, 5)).astype(np.float32)
    # a robot that jumps about: the predicted phase would move by more than a delta_phi
    states = np.random.default_rng(2).uniform(-1, 1, (12, 7))
    steps_by_ceiling = {}
    for ceiling in (0.0, 1.0):
        policy = make_policy(phase_floor=0.5, phase_ceiling=ceiling)
        with torch.no_grad():  # an untrained phase hardly moves: make it swing with the state
            for p in policy.controller.f_phi.parameters():
                p.mul_(20.0)
        policy.reset(features, np.ones(6, dtype=bool), "pour it all", np.zeros(7))
        e = policy.runtime.current().e
        with torch.no_grad():
            delta = float(DELTA_SCALE * torch.sigmoid(policy.controller.f_delta(e)))
        steps = np.diff([policy.act(s).phi for s in states])  # (11,)
        assert np.all(steps >= 0.5 * delta * (1 - 1e-4))  # the floor holds either way
        steps_by_ceiling[ceiling] = (steps, delta)
    free, delta = steps_by_ceiling[0.0]
    bounded, _ = steps_by_ceiling[1.0]
    assert np.any(free > delta * 1.01)  # the case the ceiling is for
    assert np.all(bounded <= delta * (1 + 1e-4))


@pytest.mark.parametrize(("floor", "ceiling"), [(0.5, 0.4), (0.5, -1.0), (0.5, 11.0)])
def test_a_phase_ceiling_below_the_floor_or_out_of_range_is_refused(
    floor: float, ceiling: float
) -> None:
    with pytest.raises(InvalidInputError, match="phase_ceiling"):
        PolicyConfig(phase_floor=floor, phase_ceiling=ceiling)


def test_sampled_loss_steps_estimate_the_all_steps_losses() -> None:
    from langpolicy.policy.losses import sample_loss_steps

    policy = make_policy(trajectory_points=4)
    batch = make_batch(b=4, t=30)
    with torch.no_grad():
        _, full = policy(batch)
        g = torch.Generator().manual_seed(0)
        draws = []
        for _ in range(200):
            sampled = {**batch, K.LOSS_STEPS: sample_loss_steps(batch[K.LENGTH], 4, g)}
            draws.append(policy(sampled)[1])
    for name in ("next_step", "weights"):  # the same steps as the full pass: unbiased
        mean = sum(d[name] for d in draws) / len(draws)
        assert mean == pytest.approx(full[name], rel=0.05), name
    mean_loss = sum(d["loss"] for d in draws) / len(draws)
    assert mean_loss == pytest.approx(full["loss"], rel=0.1)
    assert draws[0]["next_step"] != draws[1]["next_step"]  # the draws differ


def test_loss_steps_lie_on_steps_with_a_successor() -> None:
    from langpolicy.policy.losses import sample_loss_steps

    length = torch.tensor([30, 2, 1, 17])
    a = sample_loss_steps(length, 64, torch.Generator().manual_seed(0))
    assert a.shape == (4, 64) and a.dtype == torch.long
    assert bool((a >= 0).all()) and bool((a <= (length - 2).clamp(min=0).unsqueeze(1)).all())
    assert len(set(a[0].tolist())) > 20  # spread over the 29 steps
    again = sample_loss_steps(length, 64, torch.Generator().manual_seed(0))
    assert torch.equal(a, again)
    with pytest.raises(ValueError, match="k must be >= 1"):
        sample_loss_steps(length, 0, torch.Generator())
