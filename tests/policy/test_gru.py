"""Both GRU training backends compute what nn.GRU computes, in double precision, to float
precision; the default backend follows the measured rule (KERNEL_MAX_HIDDEN)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from langpolicy.errors import InvalidInputError, UnknownNameError
from langpolicy.policy import gru_native
from langpolicy.policy.gru import (
    BACKEND_ENV,
    GRU_BACKENDS,
    KERNEL_MAX_HIDDEN,
    default_backend,
    gru_cell,
    gru_sequence,
)

needs_kernel = pytest.mark.skipif(gru_native.kernel() is None, reason="no C compiler")
BACKENDS = [pytest.param("kernel", marks=needs_kernel), "torch"]


def _grads(gru: nn.GRU, x: torch.Tensor, h0: torch.Tensor, fn: object) -> list[torch.Tensor]:
    """The output and the gradients of x, h0 and every parameter, of a loss that mixes steps."""
    out = fn(gru, x, h0)  # type: ignore[operator]
    weight = torch.linspace(-1.0, 1.0, out.numel(), dtype=out.dtype).view_as(out)
    grads = torch.autograd.grad((out * weight).sum(), [x, h0, *gru.parameters()])
    return [out.detach(), *grads]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("hidden", [7, 32])  # 7: the kernel's generic loop; 32: vectorised
def test_outputs_and_every_gradient_match_nn_gru_in_double_precision(
    backend: str, hidden: int
) -> None:
    torch.manual_seed(0)
    gru = nn.GRU(7, hidden, batch_first=True)
    x = torch.randn(5, 40, 7, requires_grad=True)  # (B, T, I)
    h0 = torch.randn(1, 5, hidden, requires_grad=True)
    got = _grads(gru, x, h0, lambda g, a, b: gru_sequence(g, a, b, backend=backend))
    exact = nn.GRU(7, hidden, batch_first=True).double()
    exact.load_state_dict({k: v.double() for k, v in gru.state_dict().items()})
    xd, hd = (t.detach().double().requires_grad_() for t in (x, h0))
    want = _grads(exact, xd, hd, lambda g, a, b: g(a, b)[0])
    names = ["output", "x", "h0", *(n for n, _ in gru.named_parameters())]
    for name, a, b in zip(names, got, want, strict=True):
        relative = float((a.double() - b).abs().max() / b.abs().max())
        assert relative < 5e-6, f"{name}: {relative:.1e}"  # float32 rounding (~1e-6)


def test_gru_cell_is_one_step_of_nn_gru() -> None:
    torch.manual_seed(2)
    gru = nn.GRU(7, 5, batch_first=True)
    x, h = torch.randn(3, 7), torch.randn(3, 5)
    gi = x @ gru.weight_ih_l0.t() + gru.bias_ih_l0
    gh = h @ gru.weight_hh_l0.t() + gru.bias_hh_l0
    with torch.no_grad():
        want = gru(x.unsqueeze(1), h.unsqueeze(0))[0][:, 0]
        torch.testing.assert_close(gru_cell(gi, gh, h), want, atol=1e-6, rtol=1e-6)


@needs_kernel
def test_the_kernel_is_deterministic_run_to_run() -> None:
    torch.manual_seed(1)
    gru = nn.GRU(7, 32, batch_first=True)
    x = torch.randn(3, 25, 7, requires_grad=True)
    h0 = torch.zeros(1, 3, 32, requires_grad=True)
    first = _grads(gru, x, h0, lambda g, a, b: gru_sequence(g, a, b, backend="kernel"))
    second = _grads(gru, x, h0, lambda g, a, b: gru_sequence(g, a, b, backend="kernel"))
    for a, b in zip(first, second, strict=True):
        assert torch.equal(a, b)


def test_without_autograd_it_is_the_module_itself() -> None:
    gru = nn.GRU(7, 8, batch_first=True)
    x, h0 = torch.randn(2, 5, 7), torch.zeros(1, 2, 8)
    with torch.no_grad():
        assert torch.equal(gru_sequence(gru, x, h0, backend="kernel"), gru(x, h0)[0])


def test_demanding_the_kernel_for_double_tensors_is_a_clear_error() -> None:
    gru = nn.GRU(2, 3, batch_first=True).double()
    x = torch.randn(1, 4, 2, dtype=torch.double, requires_grad=True)
    with pytest.raises(InvalidInputError, match="float32 CPU tensors"):
        gru_sequence(gru, x, torch.zeros(1, 1, 3, dtype=torch.double), backend="kernel")


def test_double_tensors_train_on_nn_gru_by_default() -> None:
    gru = nn.GRU(2, 3, batch_first=True).double()
    x = torch.randn(1, 4, 2, dtype=torch.double, requires_grad=True)
    h0 = torch.zeros(1, 1, 3, dtype=torch.double)
    assert torch.equal(gru_sequence(gru, x, h0), gru(x, h0)[0])


def test_an_unsupported_gru_or_backend_is_refused() -> None:
    gru = nn.GRU(2, 3, num_layers=2, batch_first=True)
    with pytest.raises(ValueError, match="one-layer"):
        gru_sequence(gru, torch.randn(1, 4, 2, requires_grad=True), torch.zeros(2, 1, 3))
    one = nn.GRU(2, 3, batch_first=True)
    with pytest.raises(UnknownNameError, match="kernel"):
        gru_sequence(one, torch.randn(1, 4, 2), torch.zeros(1, 1, 3), backend="cuda")


@needs_kernel
def test_the_default_is_the_kernel_up_to_its_measured_size_and_nn_gru_beyond(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(BACKEND_ENV, raising=False)
    assert default_backend(KERNEL_MAX_HIDDEN) == "kernel"
    assert default_backend(KERNEL_MAX_HIDDEN + 1) == "torch"


@pytest.mark.parametrize("name", GRU_BACKENDS)
def test_the_environment_overrides_the_default(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    monkeypatch.setenv(BACKEND_ENV, name)
    assert default_backend(7) == name == default_backend(KERNEL_MAX_HIDDEN + 1)


def test_an_unknown_backend_in_the_environment_lists_the_valid_ones(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(BACKEND_ENV, "fast")
    with pytest.raises(UnknownNameError, match=r"valid: .kernel., .torch."):
        default_backend(7)


def test_disabling_the_kernel_by_environment_falls_back_to_nn_gru(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(gru_native.DISABLE_ENV, "0")
    monkeypatch.delenv(BACKEND_ENV, raising=False)
    gru_native.kernel.cache_clear()
    try:
        assert gru_native.kernel() is None
        assert default_backend(7) == "torch"
    finally:
        monkeypatch.delenv(gru_native.DISABLE_ENV)
        gru_native.kernel.cache_clear()


@needs_kernel
def test_loading_the_kernel_leaves_the_process_floating_point_mode_alone() -> None:
    """-ffast-math at the link step would switch the whole process to flush-to-zero."""
    assert gru_native.kernel() is not None
    tiny = np.finfo(np.float32).tiny
    assert np.float32(tiny) / np.float32(2) > 0  # a subnormal survives
    assert np.nextafter(np.float64(0), np.float64(1)) > 0
