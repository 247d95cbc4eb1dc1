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


# --- on a GPU (benchmarks/gpu_check.sh runs these; skipped elsewhere) ---------------------------
cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


@pytest.mark.cuda
@cuda
def test_the_gru_on_cuda_is_cudnns_with_the_cpu_numbers() -> None:
    from langpolicy.policy.gru import gru_sequence

    torch.manual_seed(0)
    gru = torch.nn.GRU(7, 32, batch_first=True)
    x, h0 = torch.randn(3, 50, 7), torch.randn(1, 3, 32)
    want = gru_sequence(gru, x, h0)
    want.sum().backward()
    want_grad = gru.weight_hh_l0.grad.clone()
    gru.zero_grad()
    g = gru.cuda()
    got = gru_sequence(g, x.cuda(), h0.cuda())
    got.sum().backward()
    assert torch.allclose(got.cpu(), want, atol=1e-4)
    assert torch.allclose(g.weight_hh_l0.grad.cpu(), want_grad, atol=1e-3)


@pytest.mark.cuda
@cuda
def test_a_policy_acts_on_cuda_as_on_the_cpu() -> None:
    import numpy as np

    features = np.random.default_rng(0).random((6, 5)).astype(np.float32)
    mask, state = np.ones(6, bool), np.zeros(7)
    runs = []
    for device in ("cpu", "cuda"):
        policy = policy_on(make_policy(), device)
        attn = policy.reset(features, mask, "pick up the red cup", state)
        out = [policy.act(state + 0.01 * t) for t in range(5)]
        runs.append((attn, [o.target for o in out]))
    assert np.allclose(runs[0][0], runs[1][0], atol=1e-5)
    assert np.allclose(runs[0][1], runs[1][1], atol=1e-4)


@pytest.mark.cuda
@cuda
def test_training_on_cuda_follows_the_cpu_run(tmp_path: Path) -> None:
    from langpolicy.train import Trainer
    from test_train import samples, tiny

    weights = []
    for device in ("cpu", "cuda"):
        trainer = Trainer(tiny(3), samples(12), samples(4, seed=1), tmp_path / device,
                          log=lambda _: None, progress=False, device=device)  # fmt: skip
        trainer.run()
        weights.append({k: v.cpu() for k, v in trainer.policy.state_dict().items()})
    assert max(float((weights[0][k] - weights[1][k]).abs().max()) for k in weights[0]) < 1e-3
    assert (tmp_path / "cuda" / "last.safetensors").is_file()
