"""State-noise augmentation: only the observed joints move, seeded, and the model's
targets stay the expert's; word noise is seeded, scaled and read by the model."""

from __future__ import annotations

import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.augment import StateNoise, perturb_states, word_offsets
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.variants import build_policy

from .conftest import make_batch, make_policy


def test_perturb_moves_the_joints_only_and_is_seeded() -> None:
    states = make_batch()[K.STATES]
    noise = StateNoise(offset=0.02, walk=0.003)
    a = perturb_states(states, noise, torch.Generator().manual_seed(3))
    b = perturb_states(states, noise, torch.Generator().manual_seed(3))
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(a[..., 6], states[..., 6])  # the gripper is left alone
    d = a[..., :6] - states[..., :6]
    assert float(d.abs().min()) > 0.0
    # the walk starts at the offset: step 0 is off by the offset alone, later steps wander
    assert 0.005 < float(d[:, 0].std()) < 0.04
    assert float((d[:, -1] - d[:, 0]).std()) > float((d[:, 1] - d[:, 0]).std())
    assert states.data_ptr() != a.data_ptr()


def test_zero_noise_is_inactive_and_bad_values_are_named() -> None:
    assert not StateNoise().active and StateNoise(walk=0.001).active
    with pytest.raises(InvalidInputError, match="offset must be in"):
        StateNoise(offset=-0.1)
    with pytest.raises(InvalidInputError, match=r"\(B, T, 7\)"):
        perturb_states(torch.zeros(3, 7), StateNoise(0.1), torch.Generator())


@pytest.mark.parametrize("variant", ["ours", "ff-step", "rnn-controller"])
def test_the_model_sees_observed_states_but_fits_the_expert(variant: str) -> None:
    batch = make_batch()
    base = make_policy()
    policy = build_policy(PolicyConfig(encoder="trainable", variant=variant), base.words)
    policy.normalizer.load_state_dict(base.normalizer.state_dict())
    with torch.no_grad():
        loss_plain, _ = policy(batch)
    same = {**batch, K.OBSERVED_STATES: batch[K.STATES].clone()}
    with torch.no_grad():
        torch.testing.assert_close(policy(same)[0], loss_plain)  # observed == true: no change
    noisy = {
        **batch,
        K.OBSERVED_STATES: perturb_states(
            batch[K.STATES], StateNoise(0.05), torch.Generator().manual_seed(0)
        ),
    }
    with torch.no_grad():
        assert float(policy(noisy)[0]) != pytest.approx(float(loss_plain), rel=1e-6)
    with pytest.raises(InvalidInputError, match="must match states"):
        policy({**batch, K.OBSERVED_STATES: batch[K.STATES][:, :5]})


def test_word_offsets_are_seeded_scaled_per_dimension_and_zero_on_padding() -> None:
    g = torch.Generator().manual_seed(0)
    table = torch.randn(50, 8, generator=g) * torch.linspace(0.1, 2.0, 8)  # (N, d)
    mask = torch.tensor([[True, True, False], [True, False, False]])
    a = word_offsets(mask, table, 0.5, torch.Generator().manual_seed(1))
    b = word_offsets(mask, table, 0.5, torch.Generator().manual_seed(1))
    torch.testing.assert_close(a, b)
    assert a.shape == (2, 3, 8)
    assert float(a[0, 2].abs().max()) == 0.0 and float(a[1, 1:].abs().max()) == 0.0
    big = word_offsets(torch.ones(400, 1, dtype=torch.bool), table, 0.5, g)[:, 0]  # (400, d)
    ratio = big.std(dim=0) / (0.5 * table.std(dim=0))  # per-dimension scale follows the table
    assert float(ratio.min()) > 0.85 and float(ratio.max()) < 1.15
    with pytest.raises(InvalidInputError, match="must be \\(B, L\\)"):
        word_offsets(mask[0], table, 0.5, g)


def test_the_model_reads_word_noise_and_refuses_a_wrong_shape() -> None:
    batch = make_batch()
    policy = make_policy()
    with torch.no_grad():
        loss_plain, _ = policy(batch)
        zero = torch.zeros(*batch[K.WORD_IDS].shape, policy.words.dim)
        torch.testing.assert_close(policy({**batch, K.WORD_NOISE: zero})[0], loss_plain)
        table = policy.words.embedding.weight[1:]
        noise = word_offsets(batch[K.WORD_MASK], table, 1.0, torch.Generator().manual_seed(0))
        assert float(policy({**batch, K.WORD_NOISE: noise})[0]) != pytest.approx(
            float(loss_plain), rel=1e-6
        )
    with pytest.raises(InvalidInputError, match="must match the word vectors"):
        policy({**batch, K.WORD_NOISE: zero[:, :4]})
