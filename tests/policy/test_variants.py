"""Every registered variant builds, trains a step, acts, round-trips a checkpoint; the
registry is the one way in, and old checkpoints (no variant) load as ours."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from langpolicy.errors import InvalidInputError, UnknownNameError
from langpolicy.evaluate.runner import RunnerConfig, run_episode
from langpolicy.perception.oracle import OraclePerception
from langpolicy.policy import batch as K
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import load_policy, save_policy
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.ensemble import EnsemblePolicy
from langpolicy.policy.language import WordTable
from langpolicy.policy.losses import LossWeights
from langpolicy.policy.model import LanguagePolicy
from langpolicy.policy.variants import VARIANTS, build_policy
from langpolicy.policy.variants.flat import MAX_CANDIDATES
from langpolicy.policy.variants.step_policy import RecurrentStepPolicy
from langpolicy.sim.scene import sample_scene
from langpolicy.train import TrainConfig, Trainer

from .conftest import VOCAB, make_batch

NAMES = (
    "ours",
    "loss-trajectory-only",
    "loss-no-attention",
    "loss-attention-trajectory",
    "ff-attention",
    "rnn-controller",
    "ff-step",
    "full-rnn",
    "pay-attention",
)
WITHOUT_ATTENTION = {"ff-attention", "full-rnn"}


def make(variant: str, seed: int = 0, **overrides: object) -> PolicyModule:
    torch.manual_seed(seed)
    cfg = PolicyConfig(encoder="trainable", variant=variant, **overrides)  # type: ignore[arg-type]
    policy = build_policy(cfg, WordTable.build("trainable", VOCAB, dim=16))
    policy.normalizer.fit(np.array([[-1.0] * 6 + [0.0], [1.0] * 6 + [1.0]]))
    return policy


def test_the_registry_lists_every_variant_and_builds_through_one_function() -> None:
    assert tuple(VARIANTS) == NAMES
    assert isinstance(make("ours"), LanguagePolicy)
    for name in NAMES:
        policy = make(name)
        assert isinstance(policy, PolicyModule) and policy.variant == name
        assert policy.has_attention == (name not in WITHOUT_ATTENTION)


def test_an_unknown_variant_names_the_field_and_every_valid_one() -> None:
    with pytest.raises(UnknownNameError, match="unknown variant 'bogus'; valid: 'ours'") as err:
        PolicyConfig(variant="bogus")
    assert all(repr(n) in str(err.value) for n in NAMES)
    with pytest.raises(InvalidInputError, match="unknown variant"):
        TrainConfig().with_overrides(["policy.variant=bogus"])
    assert TrainConfig().with_overrides(["policy.variant=full-rnn"]).policy.variant == "full-rnn"


def test_a_loss_preset_variant_refuses_other_loss_weights() -> None:
    with pytest.raises(InvalidInputError, match="fixes the loss weights"):
        PolicyConfig(variant="loss-trajectory-only", loss=LossWeights(trajectory=1.0))
    policy = make("loss-trajectory-only")
    assert isinstance(policy, LanguagePolicy)
    assert policy.loss_weights == LossWeights(attention=0, phase=0, weights=0, delta=0)
    assert make("loss-no-attention").loss_weights.attention == 0  # type: ignore[union-attr]


@pytest.mark.parametrize("name", NAMES)
def test_one_training_step_has_a_finite_loss_and_reaches_every_parameter(name: str) -> None:
    policy = make(name)
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
    loss, info = policy(make_batch())
    assert loss.shape == () and torch.isfinite(loss)
    assert info["loss"] == pytest.approx(float(loss.detach())) and "attention_accuracy" in info
    assert np.isnan(info["attention_accuracy"]) == (name in WITHOUT_ATTENTION)
    opt.zero_grad()
    loss.backward()
    missing = [
        n
        for n, p in policy.named_parameters()
        if p.requires_grad and (p.grad is None or not torch.any(p.grad != 0))
    ]
    assert missing == []
    before = {n: p.detach().clone() for n, p in policy.named_parameters()}
    opt.step()
    assert any(not torch.equal(before[n], p) for n, p in policy.named_parameters())


@pytest.mark.parametrize("name", NAMES)
def test_reset_and_act_give_a_target_an_attention_and_a_phase(name: str) -> None:
    policy = make(name).eval()
    features = np.random.default_rng(0).random((6, 5)).astype(np.float32)
    mask = np.array([True, True, True, False, False, False])
    attn = policy.reset(features, mask, "pour a little into the small red bowl", np.zeros(7))
    assert attn.shape == (6,) and np.all(attn[3:] == 0)
    assert attn.sum() == pytest.approx(1.0, abs=1e-5)
    if name in WITHOUT_ATTENTION:
        np.testing.assert_allclose(attn[:3], 1 / 3, rtol=1e-6)
    for _ in range(3):
        out = policy.act(np.zeros(7))
        assert out.target.shape == (7,) and np.isfinite(out.target).all()
        assert out.attention.shape == (6,) and 0.0 <= out.phi <= 1.0
        assert out.trajectory.ndim == 2 and out.trajectory.shape[1] == 7
    if isinstance(policy, LanguagePolicy):  # the primitive's look-ahead from phi to 1
        assert out.trajectory.shape == (20, 7)
    else:  # no look-ahead: the next target alone
        np.testing.assert_array_equal(out.trajectory, out.target[None])


@pytest.mark.parametrize("name", ["full-rnn", "rnn-controller", "pay-attention"])
def test_step_by_step_inference_matches_the_teacher_forced_pass(name: str) -> None:
    policy = make(name, seed=3).eval()
    assert isinstance(policy, RecurrentStepPolicy)
    batch = make_batch(b=1, t=10, c=6, seed=4)
    batch[K.STATES][..., 6] = 0.0  # a constant gripper: smoothing leaves the states alone
    r = policy.normalizer(batch[K.STATES])
    c, _, _ = policy.condition(policy.task_inputs(batch))
    with torch.no_grad():
        seq, _, _ = policy.net(torch.cat([r, c.unsqueeze(1).expand(-1, 10, -1)], -1))
    policy._c, policy._attention, policy._state = c, np.zeros(6), None
    for t in range(10):
        out = policy.act(batch[K.STATES][0, t].numpy())
        expected = policy.normalizer.inverse(seq[0, t]).numpy()
        np.testing.assert_allclose(out.target, expected, atol=1e-5)


@pytest.mark.parametrize("name", NAMES)
def test_a_saved_variant_loads_as_the_same_model(name: str, tmp_path: Path) -> None:
    policy = make(name, seed=5).eval()
    policy.normalizer.fit(np.random.default_rng(0).random((50, 7)))
    save_policy(policy, tmp_path / "p.safetensors")
    loaded = load_policy(tmp_path / "p.safetensors")
    assert type(loaded) is type(policy) and loaded.config == policy.config
    batch = make_batch(b=2, t=10)
    torch.testing.assert_close(policy(batch)[0], loaded(batch)[0])
    load_policy(tmp_path / "p.safetensors", expect=policy.config)


def test_a_checkpoint_saved_before_variants_existed_loads_as_ours(tmp_path: Path) -> None:
    policy = make("ours", seed=6).eval()
    save_policy(policy, tmp_path / "new.safetensors")
    with safe_open(str(tmp_path / "new.safetensors"), framework="pt") as fh:
        meta = dict(fh.metadata())
    config = json.loads(meta["config"])
    del config["variant"]  # what every checkpoint before the registry held
    meta["config"] = json.dumps(config)
    save_file(load_file(str(tmp_path / "new.safetensors")), str(tmp_path / "old.safetensors"), meta)
    loaded = load_policy(tmp_path / "old.safetensors")
    assert isinstance(loaded, LanguagePolicy) and loaded.config.variant == "ours"
    batch = make_batch(b=2, t=10)
    torch.testing.assert_close(policy(batch)[0], loaded(batch)[0])


def test_the_shipped_policy_loads_as_an_ensemble_of_ours() -> None:
    shipped = Path(__file__).parents[2] / "src" / "langpolicy" / "assets" / "policy.safetensors"
    policy = load_policy(shipped)
    assert isinstance(policy, EnsemblePolicy) and policy.variant == "ensemble"
    members = policy.policies()
    assert len(members) == 4
    assert all(isinstance(m, LanguagePolicy) and m.variant == "ours" for m in members)
    assert {m.config.phase_floor for m in members} == {0.5}
    # the run-time settings docs/model_card.md describes
    assert {(m.config.phase_ceiling, m.config.snap_sentence) for m in members} == {(2.5, True)}
    assert all(m.config.commit_attention for m in members) and len(policy.bank) == 6822


def _samples(n: int) -> list[dict[str, object]]:
    batch = make_batch(b=n, t=12, seed=n)
    return [
        {
            "states": batch[K.STATES][i, : int(batch[K.LENGTH][i])].numpy(),
            "sentence": "pick up the red cup",
            "F": batch[K.FEATURES][i].numpy(),
            "candidate_mask": batch[K.CANDIDATE_MASK][i].numpy(),
            "attention_label": int(batch[K.ATTENTION_LABEL][i]),
        }
        for i in range(n)
    ]


@pytest.mark.parametrize("name", ["full-rnn", "pay-attention", "ff-step"])
def test_the_trainer_builds_the_configured_variant(name: str, tmp_path: Path) -> None:
    cfg = TrainConfig(
        steps=2,
        batch_size=2,
        eval_every=2,
        checkpoint_every=2,
        log_every=1,
        policy=PolicyConfig(encoder="trainable", variant=name),
    )
    trainer = Trainer(cfg, _samples(4), _samples(2), tmp_path, log=lambda _: None)
    assert trainer.policy.variant == name
    trainer.run()
    assert load_policy(tmp_path / "best.safetensors").variant == name


@pytest.mark.parametrize("name", NAMES)
def test_one_closed_loop_step_per_variant(name: str) -> None:
    policy = make(name).eval()
    cfg = RunnerConfig(max_pick_steps=1, max_pour_steps=1, phi_done=2.0)
    out = run_episode(
        policy, sample_scene(1_000_003), OraclePerception(np.random.default_rng(0)), cfg=cfg
    )
    assert out.pick.steps == 1 and out.pour is not None and out.pour.steps == 1
    assert (out.pick.attended == "") == (name in WITHOUT_ATTENTION)


def test_full_rnn_pads_fewer_slots_and_refuses_more_than_the_dataset_has() -> None:
    policy = make("full-rnn")
    assert policy(make_batch(c=3))[0].isfinite()
    with pytest.raises(InvalidInputError, match="candidate slots"):
        policy(make_batch(c=MAX_CANDIDATES + 1))


def test_max_candidates_matches_the_dataset_schema() -> None:
    from langpolicy.data.schema import MAX_CANDIDATES as SCHEMA_MAX

    assert MAX_CANDIDATES == SCHEMA_MAX


def test_variants_keep_the_config_they_were_built_with() -> None:
    cfg = replace(PolicyConfig(encoder="trainable"), variant="ff-step", mlp_width=12)
    policy = build_policy(cfg, WordTable.build("trainable", VOCAB, dim=16))
    assert policy.config is cfg


@pytest.mark.parametrize("name", NAMES)
def test_every_variant_fits_the_commands_when_the_config_says_so(name: str) -> None:
    # the ablations differ from ours in the part they name, not in what they are fitted to
    batch = make_batch()
    batch[K.COMMANDS] = batch[K.STATES] + 0.3  # commands far from the next states
    on_states = make(name, target="states")
    on_commands = make(name, target="commands")
    on_commands.load_state_dict(on_states.state_dict())
    with torch.no_grad():
        l_states = on_states(batch)[1]["next_step"]
        l_commands = on_commands(batch)[1]["next_step"]
    assert l_commands != pytest.approx(l_states, rel=1e-3)
    del batch[K.COMMANDS]
    with pytest.raises(InvalidInputError, match="target 'commands' needs the batch key"):
        on_commands(batch)
