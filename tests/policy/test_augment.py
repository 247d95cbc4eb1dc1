"""State-noise augmentation: only the observed joints move, seeded, and the model's
targets stay the expert's."""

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
