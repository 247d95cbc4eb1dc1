"""Checkpoints round-trip, and damaged or mismatched ones fail with clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from langpolicy.policy.checkpoint import CheckpointError, load_policy, save_policy
from langpolicy.policy.model import PolicyConfig
from langpolicy.shipped import SHIPPED_POLICY

from .conftest import make_batch, make_policy


def test_a_saved_policy_loads_with_the_same_outputs_and_normalizer(tmp_path: Path) -> None:
    policy = make_policy(seed=4)
    policy.normalizer.fit(np.random.default_rng(0).random((50, 7)))
    save_policy(policy, tmp_path / "p.safetensors", {"note": "x"})
    loaded = load_policy(tmp_path / "p.safetensors")
    batch = make_batch(b=2, t=10)
    policy.eval()
    torch.testing.assert_close(policy(batch)[0], loaded(batch)[0])
    torch.testing.assert_close(policy.normalizer.low, loaded.normalizer.low)
    assert loaded.words.vocab == policy.words.vocab


def test_corrupted_or_missing_checkpoints_raise_checkpoint_error(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        load_policy(tmp_path / "none.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x00\x01garbage")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_policy(bad)


def test_a_checkpoint_of_another_config_names_both(tmp_path: Path) -> None:
    save_policy(make_policy(), tmp_path / "p.safetensors")
    other = PolicyConfig(encoder="trainable", controller_hidden=32)
    with pytest.raises(CheckpointError, match="controller_hidden"):
        load_policy(tmp_path / "p.safetensors", expect=other)


def test_export_changes_run_time_settings_only(tmp_path: Path) -> None:
    from langpolicy.errors import InvalidInputError
    from langpolicy.policy.checkpoint import export_policy, extra_info

    src = tmp_path / "trained.safetensors"
    save_policy(make_policy(phase_floor=1.0), src, {"step": 7})
    out = tmp_path / "shipped.safetensors"
    export_policy(src, out, {"phase_floor": 0.5})
    shipped, trained = load_policy(out), load_policy(src)
    assert shipped.config.phase_floor == 0.5 and shipped.phase_floor == 0.5
    assert trained.config.phase_floor == 1.0
    for (name, a), (_, b) in zip(
        shipped.state_dict().items(), trained.state_dict().items(), strict=True
    ):
        torch.testing.assert_close(a, b, msg=f"{name} changed on export")
    assert extra_info(out)["step"] == 7 and extra_info(out)["runtime"] == {"phase_floor": 0.5}
    with pytest.raises(InvalidInputError, match="changed the trained model"):
        export_policy(src, tmp_path / "x.safetensors", {"controller_hidden": 3})
    with pytest.raises(InvalidInputError, match="phase_floor must be in"):
        export_policy(src, tmp_path / "y.safetensors", {"phase_floor": 5.0})
    with pytest.raises(InvalidInputError, match="new file"):
        export_policy(src, src, {"phase_floor": 0.5})


@pytest.mark.parametrize("version", ["0", "2", "1.0", ""])
def test_a_checkpoint_of_another_model_version_is_refused(
    tmp_path: Path, version: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import langpolicy.policy.checkpoint as checkpoint

    assert checkpoint.MODEL_VERSION == 1  # what the files in the wild say (assets, runs)
    monkeypatch.setattr(checkpoint, "MODEL_VERSION", version)  # written as this version
    save_policy(make_policy(), tmp_path / "p.safetensors")
    monkeypatch.undo()
    with pytest.raises(CheckpointError, match=f"model version '{version}'.*reads version 1"):
        load_policy(tmp_path / "p.safetensors")


def test_a_detector_checkpoint_is_not_a_policy(tmp_path: Path) -> None:
    from langpolicy.perception.detector import Detector, save_detector
    from langpolicy.perception.network import DetectorNet, NetworkConfig

    save_detector(Detector(DetectorNet(NetworkConfig(widths=(4, 4, 8, 8), head=4))), tmp_path / "d")
    with pytest.raises(CheckpointError, match=r"is a detector file, not a policy file.*load_det"):
        load_policy(tmp_path / "d")


def test_the_shipped_policy_loads_bit_identically() -> None:
    """Every tensor of the shipped file, and nothing else, is the loaded module's state."""
    stored = load_file(str(SHIPPED_POLICY))
    state = load_policy().state_dict()
    assert sorted(state) == sorted(stored)
    assert all(torch.equal(state[k], stored[k]) for k in stored)
    assert any(k.endswith("controller.f_w.0.weight") for k in stored)  # ours' names
