"""The training loop: learns, resumes exactly, validates, and takes typed overrides."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from langpolicy.policy.model import PolicyConfig
from langpolicy.train import TrainConfig, Trainer


def samples(n: int, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = int(rng.integers(20, 31))
        phase = np.linspace(0, 1, t)[:, None]
        states = np.zeros((t, 7), dtype=np.float32)
        states[:, :6] = np.sin(phase * (1 + rng.random(6)))
        states[t // 2 :, 6] = 1.0
        features = np.zeros((6, 5), dtype=np.float32)
        features[:3] = rng.random((3, 5))
        color = ["red", "green", "blue"][i % 3]
        out.append(
            {
                "states": states,
                "sentence": f"pick up the {color} cup",
                "F": features,
                "candidate_mask": np.array([True] * 3 + [False] * 3),
                "attention_label": i % 3,
            }
        )
    return out


def tiny(steps: int, **kw: object) -> TrainConfig:
    return TrainConfig(
        steps=steps,
        batch_size=4,
        lr=3e-3,
        eval_every=5,
        checkpoint_every=5,
        log_every=5,
        policy=PolicyConfig(encoder="trainable", trajectory_points=4),
        **kw,  # type: ignore[arg-type]
    )


def test_training_lowers_the_loss(tmp_path: Path) -> None:
    trainer = Trainer(tiny(60), samples(12), samples(4, seed=1), tmp_path, log=lambda _: None)
    first = trainer.validate()["loss"]
    trainer.run()
    assert trainer.validate()["loss"] < 0.5 * first
    assert (tmp_path / "best.safetensors").is_file() and (tmp_path / "last.safetensors").is_file()
    assert any((tmp_path / "tb").iterdir())


def test_resume_gives_the_same_weights_as_an_uninterrupted_run(tmp_path: Path) -> None:
    data = samples(10)
    straight = Trainer(tiny(20), data, None, tmp_path / "a", log=lambda _: None)
    straight.run()
    first = Trainer(tiny(20), data, None, tmp_path / "b", log=lambda _: None)
    first.run(until=7)  # interrupted at step 7 (between checkpoints): "last" is saved there
    again = Trainer(tiny(20), data, None, tmp_path / "b", log=lambda _: None)
    again.resume()
    assert again.step == 7
    again.run()
    for (name, a), (_, b) in zip(
        straight.policy.state_dict().items(), again.policy.state_dict().items(), strict=True
    ):
        torch.testing.assert_close(a, b, msg=f"parameter {name} differs after resume")


def test_overrides_are_typed_and_unknown_keys_list_the_valid_ones() -> None:
    cfg = TrainConfig().with_overrides(["batch_size=8", "lr=0.01", "policy.controller_hidden=16"])
    assert cfg.batch_size == 8 and cfg.lr == 0.01 and cfg.policy.controller_hidden == 16
    with pytest.raises(ValueError, match=r"valid: .*batch_size"):
        TrainConfig().with_overrides(["bogus=1"])
    with pytest.raises(ValueError, match="key=value"):
        TrainConfig().with_overrides(["batch_size"])


def _assert_resume_is_exact_and_changes_training(
    cfg: TrainConfig, data: list[dict], tmp_path: Path
) -> None:
    """Train cfg straight through (tmp/a) and stopped at step 7 then resumed (tmp/b): the
    weights must agree, and differ from those of the plain tiny(12) config (tmp/c)."""
    straight = Trainer(cfg, data, None, tmp_path / "a", log=lambda _: None)
    straight.run()
    first = Trainer(cfg, data, None, tmp_path / "b", log=lambda _: None)
    first.run(until=7)
    again = Trainer(cfg, data, None, tmp_path / "b", log=lambda _: None)
    again.resume()
    again.run()
    for (name, a), (_, b) in zip(
        straight.policy.state_dict().items(), again.policy.state_dict().items(), strict=True
    ):
        torch.testing.assert_close(a, b, msg=f"parameter {name} differs after resume")
    plain = Trainer(tiny(12), data, None, tmp_path / "c", log=lambda _: None)
    plain.run()
    w = straight.policy.state_dict()
    assert any(not torch.equal(v, w[k]) for k, v in plain.policy.state_dict().items()), (
        "the setting changed nothing"
    )


def test_state_noise_is_resumed_exactly_and_validated(tmp_path: Path) -> None:
    data = samples(10)
    noisy = tiny(12, state_noise=0.02, state_noise_walk=0.002)
    _assert_resume_is_exact_and_changes_training(noisy, data, tmp_path)
    with pytest.raises(ValueError, match="state noise walk must be in"):
        TrainConfig(state_noise_walk=-1.0)


def test_loss_steps_are_resumed_exactly_and_validated(tmp_path: Path) -> None:
    data = samples(10)
    cfg = tiny(12, loss_steps=3)
    _assert_resume_is_exact_and_changes_training(cfg, data, tmp_path)
    with pytest.raises(ValueError, match="loss_steps must be an integer >= 0"):
        TrainConfig(loss_steps=-1)


def test_word_noise_is_resumed_exactly_and_refused_where_no_model_reads_it(
    tmp_path: Path,
) -> None:
    data = samples(10)
    _assert_resume_is_exact_and_changes_training(tiny(12, word_noise=0.5), data, tmp_path)
    with pytest.raises(ValueError, match="word_noise must be in"):
        TrainConfig(word_noise=-0.1)
    cfg = tiny(2, word_noise=0.5)
    symbolic = PolicyConfig(encoder="trainable", variant="pay-attention")
    with pytest.raises(ValueError, match="does not read word vectors"):
        Trainer(
            TrainConfig(**{**cfg.__dict__, "policy": symbolic}),
            data,
            None,
            tmp_path / "pa",
            log=lambda _: None,
        )


def test_snapshots_keep_the_policy_every_n_steps(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import extra_info

    Trainer(tiny(10, snapshot_every=4), samples(6), None, tmp_path, log=lambda _: None).run()
    snaps = sorted(p.name for p in tmp_path.glob("step-*.safetensors"))
    assert snaps == ["step-000004.safetensors", "step-000008.safetensors"]
    assert extra_info(tmp_path / snaps[0])["step"] == 4
    with pytest.raises(ValueError, match="snapshot_every must be >= 0"):
        TrainConfig(snapshot_every=-1)


def test_the_trained_policy_keeps_its_training_sentences(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import load_policy

    trainer = Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None)
    trainer.run()
    want = ("pick up the red cup", "pick up the green cup", "pick up the blue cup")
    assert trainer.policy.bank.sentences == want
    assert load_policy(tmp_path / "last.safetensors").bank.sentences == want
