"""One GRU interface for the controller's training pass, with two backends.

`nn.GRU` on a CPU records each of a sequence's time steps as a dozen small ops in the
autograd graph; for a 350-step recurrence of a few units those ops, not their arithmetic,
can be most of a training step. The "kernel" backend computes the same function with the
module's own parameters: the input projection of every step in one matrix product
(autograd keeps that part), the recurrence and its backward in the compiled loops of
gru_kernel.c (gru_native). The "torch" backend is the module itself. Which is faster
depends on the hidden size (docs/policy.md, benchmarks/gru_backends.py): `default_backend`
picks by that measurement, LANGPOLICY_GRU overrides it. Both agree to ~1e-6
(tests/policy/test_gru.py), so a result does not depend on the choice. Checkpoints and the
one-step `nn.GRU` call at inference are the same for both; `gru_cell` is the step the
ensemble's batched run time computes for several members' weights at once.
"""

from __future__ import annotations

import ctypes
import os
from typing import Any, Final, cast

import torch
from torch import nn

from langpolicy.errors import InvalidInputError, unknown
from langpolicy.policy import gru_native

GRU_BACKENDS: Final[tuple[str, ...]] = ("kernel", "torch")
""""kernel": the compiled recurrence (gru_kernel.c); "torch": nn.GRU itself."""
BACKEND_ENV: Final[str] = "LANGPOLICY_GRU"
"""Set to a name of GRU_BACKENDS to override default_backend (e.g. to time one)."""
KERNEL_MAX_HIDDEN: Final[int] = 32
"""The kernel trained faster than nn.GRU at 7, 16 and 32 hidden units (the paper's size,
and the shipped policy's) in every round measured; at 64 the rounds disagreed, so nn.GRU
is the default above 32 (benchmarks/gru_backends.py, figures in docs/policy.md)."""


def _forward_buffers(gi: torch.Tensor, h0: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """What the forward pass writes and the backward pass reads, for gi (T, B, 3H):
    out (T, B, H), rz (T, B, 2H) = [r_t, z_t], n (T, B, H), ghn (T, B, H) = W_hn h + b_hn."""
    steps, batch, three_h = gi.shape
    hidden = three_h // 3
    out = gi.new_empty(steps, batch, hidden)
    return out, gi.new_empty(steps, batch, 2 * hidden), torch.empty_like(out), torch.empty_like(out)


def _ptr(t: torch.Tensor) -> Any:
    return ctypes.cast(t.data_ptr(), gru_native.FLOAT_P)


class _NativeRecurrence(torch.autograd.Function):
    """h_t = (1 - z_t) n_t + z_t h_{t-1} over pre-projected inputs (PyTorch's GRU, see
    gru_cell), forward and backward in the compiled kernel (gru_kernel.c): no Python-level
    op per time step."""

    @staticmethod
    def forward(
        ctx: Any, gi: torch.Tensor, h0: torch.Tensor, w_hh: torch.Tensor, b_hh: torch.Tensor
    ) -> torch.Tensor:
        lib = gru_native.kernel()
        assert lib is not None
        gi, h0 = gi.contiguous(), h0.contiguous()
        w, b = w_hh.detach().contiguous(), b_hh.detach().contiguous()
        steps, batch, three_h = gi.shape
        hidden = three_h // 3
        out, rz, n, ghn = _forward_buffers(gi, h0)
        code = lib.gru_forward(steps, batch, hidden, *map(_ptr, (gi, h0, w, b, out, rz, n, ghn)))
        if code != 0:
            raise MemoryError("gru_forward could not allocate its work space")
        ctx.save_for_backward(h0, w, out, rz, n, ghn)
        return out

    @staticmethod
    def backward(
        ctx: Any, d_out: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        lib = gru_native.kernel()
        assert lib is not None
        h0, w, out, rz, n, ghn = ctx.saved_tensors
        d_out = d_out.contiguous()
        steps, batch, hidden = out.shape
        d_gi = d_out.new_empty(steps, batch, 3 * hidden)
        dh = torch.zeros_like(h0)
        d_w_hh = torch.zeros_like(w)
        d_b_hh = w.new_zeros(3 * hidden)
        code = lib.gru_backward(
            steps,
            batch,
            hidden,
            *map(_ptr, (d_out, h0, w, out, rz, n, ghn, d_gi, dh, d_w_hh, d_b_hh)),
        )
        if code != 0:
            raise MemoryError("gru_backward could not allocate its work space")
        return d_gi, dh, d_w_hh, d_b_hh


def default_backend(hidden: int) -> str:
    """The faster backend for a GRU of `hidden` units on a CPU (KERNEL_MAX_HIDDEN), unless
    BACKEND_ENV names one; "torch" where the kernel cannot be built."""
    chosen = os.environ.get(BACKEND_ENV)
    if chosen:
        if chosen not in GRU_BACKENDS:
            raise unknown(BACKEND_ENV, chosen, GRU_BACKENDS)
        return chosen
    if hidden > KERNEL_MAX_HIDDEN or gru_native.kernel() is None:
        return "torch"
    return "kernel"


def gru_sequence(
    gru: nn.GRU, x: torch.Tensor, h0: torch.Tensor, backend: str | None = None
) -> torch.Tensor:
    """The output of `gru(x, h0)[0]` for a one-layer, batch-first, unidirectional nn.GRU.

    x (B, T, I), h0 (1, B, H) -> h (B, T, H). Outside autograd (inference, no_grad) and on
    CUDA (cuDNN's GRU: one fused kernel per sequence) it simply calls the module.
    `backend`: a name of GRU_BACKENDS (None: default_backend for the GRU's size).
    """
    if gru.num_layers != 1 or gru.bidirectional or not gru.batch_first or not gru.bias:
        raise ValueError("gru_sequence supports a one-layer, batch-first, biased, one-way GRU")
    if backend is not None and backend not in GRU_BACKENDS:
        raise unknown("GRU backend", backend, GRU_BACKENDS)
    if not torch.is_grad_enabled() or x.device.type == "cuda":
        return gru(x, h0)[0]  # outside autograd, or on a GPU: cuDNN's fused GRU
    if backend is None:
        can = x.dtype == torch.float32 and x.device.type == "cpu"
        backend = default_backend(gru.hidden_size) if can else "torch"
    if backend == "torch":
        return gru(x, h0)[0]
    if not (x.dtype == torch.float32 and x.device.type == "cpu" and gru_native.kernel()):
        raise InvalidInputError("the compiled GRU needs float32 CPU tensors and a C compiler")
    w_ih, b_ih, w_hh, b_hh = (
        cast(torch.Tensor, getattr(gru, name))
        for name in ("weight_ih_l0", "bias_ih_l0", "weight_hh_l0", "bias_hh_l0")
    )
    gi = torch.addmm(b_ih, x.transpose(0, 1).reshape(-1, x.shape[-1]), w_ih.t())
    gi = gi.view(x.shape[1], x.shape[0], -1)  # (T, B, 3H)
    out = _NativeRecurrence.apply(gi, h0[0], w_hh, b_hh)  # (T, B, H)
    return cast(torch.Tensor, out).transpose(0, 1)


def gru_cell(gi: torch.Tensor, gh: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """One GRU step from its projections, as PyTorch's GRU: gi = W_ih x + b_ih (..., 3H),
    gh = W_hh h + b_hh (..., 3H), h (..., H) -> h' = (1 - z) n + z h with
    r = sigmoid(gi_r + gh_r), z = sigmoid(gi_z + gh_z), n = tanh(gi_n + r gh_n)."""
    i_r, i_z, i_n = gi.chunk(3, dim=-1)
    h_r, h_z, h_n = gh.chunk(3, dim=-1)
    reset = torch.sigmoid(i_r + h_r)
    update = torch.sigmoid(i_z + h_z)
    return (1.0 - update) * torch.tanh(i_n + reset * h_n) + update * h
