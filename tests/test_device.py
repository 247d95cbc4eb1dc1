"""langpolicy.device: --device cuda is refused where CUDA is absent, naming what is
available, before any work; auto picks cuda exactly when it is there."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from langpolicy.cli import main
from langpolicy.device import DeviceError, policy_on, resolve_device
from langpolicy.errors import UnknownNameError
from policy.conftest import make_policy


@pytest.fixture
def no_cuda(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


@pytest.fixture
def with_cuda(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)


def test_cuda_is_refused_without_a_gpu_listing_what_is_available(no_cuda: None) -> None:
    with pytest.raises(DeviceError, match=r"--device cuda: no CUDA device here .*available: cpu"):
        resolve_device("cuda")
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device("cpu") == torch.device("cpu")


def test_cuda_and_auto_give_cuda_where_a_gpu_is_seen(with_cuda: None) -> None:
    assert resolve_device("cuda") == torch.device("cuda")
    assert resolve_device("auto") == torch.device("cuda")


def test_an_unknown_device_names_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match="valid: 'cpu', 'cuda', 'auto'"):
        resolve_device("tpu")


def test_a_policy_stays_as_it_is_on_the_cpu(no_cuda: None) -> None:
    policy = make_policy()
    assert policy_on(policy, "cpu") is policy
    with pytest.raises(DeviceError, match="available: cpu"):
        policy_on(policy, "cuda")


@pytest.mark.parametrize(
    "argv",
    [
        ["policy", "train", "--data", "nowhere", "--out", "{out}", "--device", "cuda"],
        ["evaluate", "--model", "{model}", "--out", "{out}", "--device", "cuda"],
        ["detector", "train", "--out", "{out}", "--images", "x", "--device", "cuda"],
    ],
)
def test_the_commands_refuse_cuda_in_one_line_before_any_work(
    argv: list[str], no_cuda: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from langpolicy.policy.checkpoint import save_policy

    model = tmp_path / "tiny.safetensors"
    save_policy(make_policy(), model)
    out = tmp_path / "out"
    args = [a.format(out=out, model=model) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no CUDA device here" in err[0] and "available: cpu" in err[0]
    assert not out.exists()
