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


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_resume_with_validation_keeps_best_val_and_the_best_checkpoint(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import extra_info, load_policy

    data, val = samples(10), samples(4, seed=1)
    straight = Trainer(tiny(20), data, val, tmp_path / "a", log=lambda _: None)
    straight.run()
    first = Trainer(tiny(20), data, val, tmp_path / "b", log=lambda _: None)
    first.run(until=10)  # validated at 5 and 10
    assert first.best_val < float("inf")
    again = Trainer(tiny(20), data, val, tmp_path / "b", log=lambda _: None)
    again.resume()
    assert again.best_val == first.best_val and again.step == 10
    assert [r["step"] for r in again.history] == [5, 10]
    again.run()
    assert again.best_val == straight.best_val
    assert [r["step"] for r in again.history] == [5, 10, 15, 20]
    best_a, best_b = tmp_path / "a" / "best.safetensors", tmp_path / "b" / "best.safetensors"
    assert extra_info(best_b)["step"] == extra_info(best_a)["step"]
    assert extra_info(best_b)["best_val"] == straight.best_val
    assert _same_weights(load_policy(best_a), load_policy(best_b))


def test_a_corrupt_or_missing_training_state_is_a_checkpoint_error(tmp_path: Path) -> None:
    from langpolicy.errors import CheckpointError

    Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None).run()
    (tmp_path / "state.pt").write_bytes(b"\x80\x02 not a torch file")
    with pytest.raises(CheckpointError, match=r"state\.pt: corrupted training state"):
        Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None).resume()
    (tmp_path / "state.pt").unlink()
    with pytest.raises(CheckpointError, match="training state not found"):
        Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None).resume()


def test_resume_refuses_weights_of_another_config(tmp_path: Path) -> None:
    from langpolicy.errors import CheckpointError

    Trainer(tiny(5), samples(6), None, tmp_path, log=lambda _: None).run()
    other = TrainConfig(**{**tiny(5).__dict__, "policy": PolicyConfig(encoder="trainable")})
    with pytest.raises(CheckpointError, match="trajectory_points"):
        Trainer(other, samples(6), None, tmp_path, log=lambda _: None).resume()


def test_resume_refuses_weights_and_state_of_different_saves(tmp_path: Path) -> None:
    import shutil

    from langpolicy.errors import CheckpointError

    first = Trainer(tiny(10), samples(6), None, tmp_path, log=lambda _: None)
    first.run(until=5)
    shutil.copy(tmp_path / "state.pt", tmp_path / "state-5.pt")
    first.run()  # last is now step 10
    (tmp_path / "state-5.pt").replace(tmp_path / "state.pt")  # weights 10, state 5
    with pytest.raises(CheckpointError, match=r"state\.pt is stale"):
        Trainer(tiny(10), samples(6), None, tmp_path, log=lambda _: None).resume()


def test_the_cli_resume_continues_a_run_exactly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    import langpolicy.train as train_module
    from langpolicy.cli import main
    from langpolicy.policy.checkpoint import load_policy

    data = {"train": samples(10), "validation": samples(4, seed=1)}
    monkeypatch.setattr(train_module, "load_samples", lambda dirs, split, c: data[split])
    settings = ["steps=20", "batch_size=4", "lr=0.003", "eval_every=5", "checkpoint_every=5"]
    settings += ["log_every=5", "policy.trajectory_points=4"]
    argv = ["policy", "train", "--data", "d", "--encoder", "trainable", "--set", *settings]

    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    straight = json.loads(capsys.readouterr().out)
    assert straight["step"] == 20
    # the same run killed at step 10, then `--resume`
    cfg = TrainConfig(policy=PolicyConfig(encoder="trainable")).with_overrides(settings)
    Trainer(cfg, data["train"], data["validation"], tmp_path / "b", log=lambda _: None).run(
        until=10
    )
    assert main([*argv, "--out", str(tmp_path / "b"), "--resume"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["step"] == 20 and resumed["best_val_loss"] == straight["best_val_loss"]
    a, b = (load_policy(tmp_path / r / "last.safetensors") for r in ("a", "b"))
    assert _same_weights(a, b)
    # without --resume the directory's run would start again from step 0; with it and no
    # run there, the error names the missing file
    assert main([*argv, "--out", str(tmp_path / "none"), "--resume"]) == 2
    assert "last.safetensors" in capsys.readouterr().err


def test_the_initial_weights_come_from_the_seed_and_the_global_rng_is_left_alone(
    tmp_path: Path,
) -> None:
    data = samples(6)
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a = Trainer(tiny(5), data, None, tmp_path / "a", log=lambda _: None)
    assert torch.equal(torch.random.get_rng_state(), before)  # nothing drawn from it
    torch.manual_seed(456)  # another global state: the same weights
    b = Trainer(tiny(5), data, None, tmp_path / "b", log=lambda _: None)
    assert _same_weights(a.policy, b.policy)
    c = Trainer(tiny(5, seed=1), data, None, tmp_path / "c", log=lambda _: None)
    assert not _same_weights(a.policy, c.policy)


def test_resume_leaves_the_global_rng_alone(tmp_path: Path) -> None:
    data = samples(6)
    Trainer(tiny(10), data, None, tmp_path, log=lambda _: None).run(until=4)
    torch.manual_seed(7)
    before = torch.random.get_rng_state()
    again = Trainer(tiny(10), data, None, tmp_path, log=lambda _: None)
    again.resume()
    assert torch.equal(torch.random.get_rng_state(), before)


def test_loading_the_shipped_models_leaves_the_global_rng_alone() -> None:
    from langpolicy.grounding.parser import _LOADED, load_grounder
    from langpolicy.perception.detector import load_detector
    from langpolicy.policy.checkpoint import load_policy

    torch.manual_seed(11)
    before = torch.random.get_rng_state()
    _LOADED.clear()  # built from the file, not taken from the cache
    load_policy(), load_detector(), load_grounder()
    assert torch.equal(torch.random.get_rng_state(), before)


# --- fine-tuning (TrainConfig.init) ------------------------------------------------------


def _trained(path: Path, seed: int) -> Path:
    Trainer(tiny(5, seed=seed), samples(6, seed=seed), None, path, log=lambda _: None).run()
    return path / "last.safetensors"


def _louder(data: list[dict]) -> list[dict]:
    """The same samples with states twice as large: a refitted normalizer would differ."""
    return [{**s, "states": 2.0 * s["states"], "sentence": "grab the red cup"} for s in data]


def test_fine_tuning_starts_from_the_init_and_keeps_its_model(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import load_policy

    src = _trained(tmp_path / "a", seed=0)
    before = load_policy(src)
    cfg = TrainConfig(steps=3, batch_size=4, eval_every=5, checkpoint_every=5, init=str(src))
    tuned = Trainer(cfg, _louder(samples(8, seed=3)), None, tmp_path / "b", log=lambda _: None)
    assert _same_weights(tuned.policy, before)  # normalizer included: it is not refitted
    assert tuned.cfg.policy == before.config  # the init's model, not the default config
    assert tuned.policy.bank.sentences == (*before.bank.sentences, "grab the red cup")
    tuned.run()
    assert not _same_weights(tuned.policy, before)
    assert load_policy(tmp_path / "b" / "last.safetensors").config == before.config
    louder = _louder(samples(8, seed=3))
    scratch = Trainer(tiny(3), louder, None, tmp_path / "c", log=lambda _: None)
    assert not _same_weights(scratch.policy, before)  # without init: cfg.seed's weights


def test_fine_tuning_takes_one_member_of_an_ensemble_by_its_index(tmp_path: Path) -> None:
    from langpolicy.policy.checkpoint import ensemble_policies, load_policy

    one, two = _trained(tmp_path / "a", seed=0), _trained(tmp_path / "b", seed=1)
    both = tmp_path / "e.safetensors"
    ensemble_policies([one, two], both)

    def init(spec: str) -> Trainer:
        cfg = TrainConfig(steps=1, batch_size=4, init=spec)
        return Trainer(cfg, samples(4), None, tmp_path / "t", log=lambda _: None)

    assert _same_weights(init(f"{both}#1").policy, load_policy(two))
    assert _same_weights(init(f"{both}#0").policy, load_policy(one))
    with pytest.raises(ValueError, match=r"ensemble of 2 policies; name one as .*#K, K in 0\.\.1"):
        init(str(both))
    with pytest.raises(ValueError, match=r"has members 0\.\.1, not #2"):
        init(f"{both}#2")
    with pytest.raises(ValueError, match="is one policy, not an ensemble; drop '#0'"):
        init(f"{one}#0")


def test_fine_tuning_refuses_model_settings_other_than_the_inits(tmp_path: Path) -> None:
    src = _trained(tmp_path / "a", seed=0)
    same = tiny(1, init=str(src))  # the recipe's own policy.* settings: accepted
    assert Trainer(same, samples(4), None, tmp_path / "s", log=lambda _: None).step == 0
    other = TrainConfig(
        steps=1, init=str(src), policy=PolicyConfig(encoder="trainable", trajectory_points=6)
    )
    with pytest.raises(ValueError, match=r"policy\.trajectory_points=4; the settings given say 6"):
        Trainer(other, samples(4), None, tmp_path / "o", log=lambda _: None)
