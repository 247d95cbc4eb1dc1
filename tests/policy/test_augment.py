"""Training augmentations: state noise moves only the observed joints, seeded, the model's
targets staying the expert's; word swaps hit real words only, with word-like vectors."""

from __future__ import annotations

import pytest
import torch

from langpolicy.errors import InvalidInputError
from langpolicy.policy import batch as K
from langpolicy.policy.augment import StateNoise, perturb_states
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


def test_word_swaps_hit_real_words_at_the_rate_asked_with_word_like_vectors() -> None:
    from langpolicy.policy.augment import draw_word_swaps

    g = torch.Generator().manual_seed(0)
    table = torch.cat([torch.zeros(1, 8), torch.randn(40, 8) * 0.5 + 2.0])  # row 0: padding
    ids = torch.randint(1, 41, (200, 15), generator=g)
    ids[:, 10:] = 0  # padding
    mask, vectors = draw_word_swaps(ids, table, 0.2, torch.Generator().manual_seed(1))
    assert mask.shape == ids.shape and vectors.shape == (200, 15, 8)
    assert not bool(mask[:, 10:].any())  # padding is never swapped
    assert float(mask[:, :10].float().mean()) == pytest.approx(0.2, abs=0.03)
    drawn = vectors[mask]  # (N, 8): the table's mean and spread, not any of its rows
    assert torch.allclose(drawn.mean(0), table[1:].mean(0), atol=0.15)
    assert float(drawn.std(0).mean()) == pytest.approx(float(table[1:].std(0).mean()), rel=0.2)
    again = draw_word_swaps(ids, table, 0.2, torch.Generator().manual_seed(1))
    assert torch.equal(again[0], mask) and torch.equal(again[1], vectors)
    with pytest.raises(ValueError, match="word swap probability must be in"):
        draw_word_swaps(ids, table, 1.0, g)


def test_swapped_words_replace_exactly_the_masked_positions() -> None:
    from langpolicy.policy import batch as K
    from langpolicy.policy.augment import swapped_words

    words = torch.zeros(2, 3, 4)
    mask = torch.tensor([[True, False, False], [False, False, True]])
    batch = {K.WORD_SWAP_MASK: mask, K.WORD_SWAP: torch.ones(2, 3, 4)}
    out = swapped_words(batch, words)
    assert torch.equal(out[mask], torch.ones(2, 4)) and torch.equal(out[~mask], torch.zeros(4, 4))
    assert swapped_words({}, words) is words
    with pytest.raises(ValueError, match="must match the word vectors"):
        swapped_words({**batch, K.WORD_SWAP: torch.ones(2, 3, 5)}, words)
