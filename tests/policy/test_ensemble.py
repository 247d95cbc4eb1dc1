"""EnsemblePolicy acts with its members' mean, saves and loads as one file, and is refused
where one policy is expected."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from langpolicy.cli import main
from langpolicy.errors import CheckpointError, InvalidInputError
from langpolicy.policy.base import PolicyModule
from langpolicy.policy.checkpoint import (
    ensemble_policies,
    export_policy,
    extra_info,
    load_policy,
    save_policy,
)
from langpolicy.policy.config import PolicyConfig
from langpolicy.policy.ensemble import EnsemblePolicy
from langpolicy.policy.language import WordTable
from langpolicy.policy.variants import build_policy

from .conftest import VOCAB, make_batch

FEATURES = np.random.default_rng(0).random((6, 5)).astype(np.float32)
MASK = np.array([True, True, True, False, False, False])
SENTENCE = "pour some into the red bowl"


def member(seed: int, variant: str = "ours") -> PolicyModule:
    torch.manual_seed(seed)
    cfg = PolicyConfig(encoder="trainable", variant=variant)
    policy = build_policy(cfg, WordTable.build("trainable", VOCAB, dim=16))
    policy.normalizer.fit(np.random.default_rng(seed).random((50, 7)) * 2 - 1)
    return policy.eval()


def rollout(policy: PolicyModule, steps: int = 4) -> list[tuple[np.ndarray, float, np.ndarray]]:
    attention = policy.reset(FEATURES, MASK, SENTENCE, np.zeros(7))
    out = []
    for t in range(steps):
        o = policy.act(np.full(7, 0.05 * t))
        out.append((o.target, o.phi, o.trajectory))
    return [(attention, 0.0, attention[None]), *out]


def test_the_ensemble_sends_the_mean_of_its_members_targets_and_phases() -> None:
    members = [member(s) for s in (1, 2, 3)]
    alone = [rollout(m, steps=25) for m in members]
    ensemble = EnsemblePolicy([member(s) for s in (1, 2, 3)])
    together = rollout(ensemble, steps=25)
    assert ensemble._stacked is not None  # all ours: the batched step
    close = {"rtol": 1e-5, "atol": 1e-6}
    for t, (target, phi, trajectory) in enumerate(together):
        np.testing.assert_allclose(target, np.mean([a[t][0] for a in alone], 0), **close)
        assert phi == pytest.approx(np.mean([a[t][1] for a in alone]), abs=1e-6)
        np.testing.assert_allclose(trajectory, np.mean([a[t][2] for a in alone], 0), **close)
    assert together[0][0].shape == (6,) and np.all(together[0][0][3:] == 0)  # mean attention
    assert together[0][0].sum() == pytest.approx(1.0, abs=1e-5)


def test_the_batched_step_keeps_each_members_phase_ceiling() -> None:
    def bounded(seed: int, ceiling: float) -> PolicyModule:
        m = member(seed)
        with torch.no_grad():  # an untrained phase hardly moves: make it swing with the state
            for p in m.controller.f_phi.parameters():  # type: ignore[attr-defined]
                p.mul_(4.0)
        m.config = PolicyConfig.from_dict({**m.config.to_dict(), "phase_ceiling": ceiling})
        return m

    ceilings = {1: 0.0, 2: 0.6, 3: 1.0}
    alone = [rollout(bounded(s, c), steps=25) for s, c in ceilings.items()]
    ensemble = EnsemblePolicy([bounded(s, c) for s, c in ceilings.items()])
    together = rollout(ensemble, steps=25)
    assert ensemble._stacked is not None
    for t, (target, phi, _) in enumerate(together):
        np.testing.assert_allclose(target, np.mean([a[t][0] for a in alone], 0), 1e-5, 1e-6)
        assert phi == pytest.approx(np.mean([a[t][1] for a in alone]), abs=1e-6)
    free = [phi for _, phi, _ in rollout(bounded(3, 0.0), steps=25)]
    assert not np.allclose(free, [phi for _, phi, _ in alone[2]])  # the ceiling acted


def test_members_without_a_look_ahead_make_the_trajectory_the_next_target() -> None:
    ens = EnsemblePolicy([member(1), member(2, "ff-step")])
    ens.reset(FEATURES, MASK, SENTENCE, np.zeros(7))
    assert ens._stacked is None  # not all ours: member by member
    out = ens.act(np.zeros(7))
    np.testing.assert_array_equal(out.trajectory, out.target[None])


def test_an_ensemble_round_trips_through_one_file(tmp_path: Path) -> None:
    ens = EnsemblePolicy([member(1), member(2)])
    save_policy(ens, tmp_path / "ens.safetensors", {"note": "x"})
    loaded = load_policy(tmp_path / "ens.safetensors")
    assert isinstance(loaded, EnsemblePolicy) and len(loaded.members) == 2
    for a, b in zip(rollout(ens), rollout(loaded), strict=True):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-6)
    batch = make_batch(b=2, t=10)
    with torch.no_grad():
        torch.testing.assert_close(ens(batch)[0], loaded(batch)[0])
    with pytest.raises(CheckpointError, match="is an ensemble of 2 policies, not one policy"):
        load_policy(tmp_path / "ens.safetensors", expect=PolicyConfig(encoder="trainable"))


def test_fewer_than_two_members_or_a_nested_ensemble_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="at least 2 policies, got 1"):
        EnsemblePolicy([member(1)])
    with pytest.raises(InvalidInputError, match=r"members \[1\] are ensembles themselves"):
        EnsemblePolicy([member(1), EnsemblePolicy([member(2), member(3)])])


def test_the_command_joins_files_keeps_the_step_limits_and_export_reaches_every_member(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = []
    for i, limit in enumerate((150, 170)):
        paths.append(tmp_path / f"m{i}.safetensors")
        save_policy(member(i), paths[-1], {"max_pick_steps": limit, "max_pour_steps": 200 + i})
    out = tmp_path / "ens.safetensors"
    assert main(["policy", "ensemble", *map(str, paths), "--out", str(out)]) == 0
    assert "an ensemble of 2 policies" in capsys.readouterr().out
    extra = extra_info(out)
    assert (extra["max_pick_steps"], extra["max_pour_steps"]) == (170, 201)
    assert [m["max_pick_steps"] for m in extra["members"]] == [150, 170]
    exported = export_policy(out, tmp_path / "slow.safetensors", {"phase_floor": 0.25})
    assert isinstance(exported, EnsemblePolicy)
    again = load_policy(tmp_path / "slow.safetensors")
    assert isinstance(again, EnsemblePolicy)
    assert [m.config.phase_floor for m in again.policies()] == [0.25, 0.25]
    with pytest.raises(InvalidInputError, match="to a new file"):
        ensemble_policies([paths[0], out], out)


def test_a_damaged_ensemble_header_is_a_clear_error(tmp_path: Path) -> None:
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    save_policy(EnsemblePolicy([member(1), member(2)]), tmp_path / "ens.safetensors")
    with safe_open(str(tmp_path / "ens.safetensors"), framework="pt") as fh:
        meta = dict(fh.metadata())
    meta["ensemble"] = "[{not json"
    save_file(load_file(str(tmp_path / "ens.safetensors")), str(tmp_path / "bad.safetensors"), meta)
    with pytest.raises(CheckpointError, match=r"bad\.safetensors: damaged ensemble header"):
        load_policy(tmp_path / "bad.safetensors")
