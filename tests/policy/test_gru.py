"""The hand-written GRU training pass computes exactly what nn.GRU computes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from langpolicy.policy import gru_native
from langpolicy.policy.gru import gru_sequence

needs_kernel = pytest.mark.skipif(gru_native.kernel() is None, reason="no C compiler")


def _grads(
    gru: nn.GRU, x: torch.Tensor, h0: torch.Tensor, fn: object
) -> tuple[torch.Tensor, list[torch.Tensor]]:
    out = fn(gru, x, h0)  # type: ignore[operator]
    weight = torch.linspace(-1.0, 1.0, out.numel()).view_as(out)  # a loss that mixes steps
    grads = torch.autograd.grad((out * weight).sum(), [x, h0, *gru.parameters()])
    return out, list(grads)


@pytest.mark.parametrize("native", [False, pytest.param(True, marks=needs_kernel)])
@pytest.mark.parametrize("hidden", [7, 32])  # 7: the kernel's generic loop; 32: vectorised
def test_outputs_and_every_gradient_match_nn_gru(native: bool, hidden: int) -> None:
    torch.manual_seed(0)
    gru = nn.GRU(7, hidden, batch_first=True)
    x = torch.randn(5, 40, 7, requires_grad=True)  # (B, T, I)
    h0 = torch.randn(1, 5, hidden, requires_grad=True)
    ref, ref_grads = _grads(gru, x, h0, lambda g, a, b: g(a, b)[0])
    out, grads = _grads(gru, x, h0, lambda g, a, b: gru_sequence(g, a, b, native=native))
    torch.testing.assert_close(out, ref, atol=1e-5, rtol=1e-5)
    names = ["x", "h0", *(n for n, _ in gru.named_parameters())]
    for name, a, b in zip(names, grads, ref_grads, strict=True):
        torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4, msg=f"gradient of {name}")


def test_the_python_recurrence_passes_gradcheck_in_double_precision() -> None:
    torch.manual_seed(0)
    gru = nn.GRU(3, 4, batch_first=True).double()
    x = torch.randn(2, 6, 3, dtype=torch.double, requires_grad=True)
    h0 = torch.randn(1, 2, 4, dtype=torch.double, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: gru_sequence(gru, a, b, native=False), (x, h0))


@needs_kernel
def test_the_kernel_is_deterministic_run_to_run() -> None:
    torch.manual_seed(1)
    gru = nn.GRU(7, 32, batch_first=True)
    x = torch.randn(3, 25, 7, requires_grad=True)
    h0 = torch.zeros(1, 3, 32, requires_grad=True)
    first = _grads(gru, x, h0, lambda g, a, b: gru_sequence(g, a, b, native=True))[1]
    second = _grads(gru, x, h0, lambda g, a, b: gru_sequence(g, a, b, native=True))[1]
    for a, b in zip(first, second, strict=True):
        assert torch.equal(a, b)


def test_without_autograd_it_is_the_module_itself() -> None:
    gru = nn.GRU(7, 8, batch_first=True)
    x, h0 = torch.randn(2, 5, 7), torch.zeros(1, 2, 8)
    with torch.no_grad():
        assert torch.equal(gru_sequence(gru, x, h0), gru(x, h0)[0])


def test_demanding_the_kernel_for_double_tensors_is_a_clear_error() -> None:
    gru = nn.GRU(2, 3, batch_first=True).double()
    x = torch.randn(1, 4, 2, dtype=torch.double, requires_grad=True)
    with pytest.raises(RuntimeError, match="float32 CPU tensors"):
        gru_sequence(gru, x, torch.zeros(1, 1, 3, dtype=torch.double), native=True)


def test_an_unsupported_gru_is_refused() -> None:
    gru = nn.GRU(2, 3, num_layers=2, batch_first=True)
    with pytest.raises(ValueError, match="one-layer"):
        gru_sequence(gru, torch.randn(1, 4, 2, requires_grad=True), torch.zeros(2, 1, 3))


def test_disabling_the_kernel_by_environment_falls_back(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(gru_native.DISABLE_ENV, "0")
    gru_native.kernel.cache_clear()
    try:
        assert gru_native.kernel() is None
    finally:
        monkeypatch.delenv(gru_native.DISABLE_ENV)
        gru_native.kernel.cache_clear()


def test_loading_the_kernel_leaves_the_process_floating_point_mode_alone() -> None:
    """-ffast-math at the link step would switch the whole process to flush-to-zero."""
    from langpolicy.policy.gru_native import kernel

    if kernel() is None:
        pytest.skip("no C compiler")
    tiny = np.finfo(np.float32).tiny
    assert np.float32(tiny) / np.float32(2) > 0  # a subnormal survives
    assert np.nextafter(np.float64(0), np.float64(1)) > 0
