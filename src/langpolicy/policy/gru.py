"""The controller GRU's training pass: PyTorch's GRU with backpropagation through time by hand.

`nn.GRU` on a CPU records each of a sequence's time steps as a dozen small ops in the
autograd graph; for the controller's 350-step, 32-unit recurrence those ops, not their
arithmetic, were most of a training step. `gru_sequence` computes the same function with
the module's own parameters: the input projection of every step in one matrix product
(autograd keeps that part), the recurrence and its backward in the compiled loops of
gru_kernel.c (gru_native), or, without a C compiler, in the PyTorch loops of
`_Recurrence` (no faster than nn.GRU, but the same numbers). Checkpoints and the
one-step `nn.GRU` call at inference are unchanged; tests/policy/test_gru.py checks the
outputs and every gradient against nn.GRU.
"""

from __future__ import annotations

import ctypes
from typing import Any, cast

import torch
from torch import nn

from langpolicy.policy import gru_native


def _forward_buffers(gi: torch.Tensor, h0: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """What the forward pass writes and the backward pass reads, for gi (T, B, 3H):
    out (T, B, H), rz (T, B, 2H) = [r_t, z_t], n (T, B, H), ghn (T, B, H) = W_hn h + b_hn."""
    steps, batch, three_h = gi.shape
    hidden = three_h // 3
    out = gi.new_empty(steps, batch, hidden)
    return out, gi.new_empty(steps, batch, 2 * hidden), torch.empty_like(out), torch.empty_like(out)


class _Recurrence(torch.autograd.Function):
    """h_t = (1 - z_t) n_t + z_t h_{t-1} over pre-projected inputs (PyTorch's GRU):
    r_t = sigmoid(gi_r + W_hr h + b_hr), z_t = sigmoid(gi_z + W_hz h + b_hz),
    n_t = tanh(gi_n + r_t (W_hn h + b_hn))."""

    @staticmethod
    def forward(
        ctx: Any, gi: torch.Tensor, h0: torch.Tensor, w_hh: torch.Tensor, b_hh: torch.Tensor
    ) -> torch.Tensor:
        # gi (T, B, 3H) = x W_ih^T + b_ih; h0 (B, H); w_hh (3H, H); b_hh (3H,) -> (T, B, H)
        hidden = gi.shape[2] // 3
        out, rz, n, ghn = _forward_buffers(gi, h0)
        w_t = w_hh.t()
        h = h0
        for t in range(gi.shape[0]):
            gh = torch.addmm(b_hh, h, w_t)  # (B, 3H)
            torch.sigmoid(gi[t, :, : 2 * hidden] + gh[:, : 2 * hidden], out=rz[t])
            ghn[t] = gh[:, 2 * hidden :]
            torch.tanh(gi[t, :, 2 * hidden :] + rz[t, :, :hidden] * ghn[t], out=n[t])
            # h_t = n + z (h - n)
            torch.addcmul(n[t], rz[t, :, hidden:], h - n[t], out=out[t])
            h = out[t]
        ctx.save_for_backward(h0, w_hh, out, rz, n, ghn)
        return out

    @staticmethod
    def backward(
        ctx: Any, d_out: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        h0, w_hh, out, rz, n, ghn = ctx.saved_tensors
        steps, batch, hidden = out.shape
        d_gi = d_out.new_empty(steps, batch, 3 * hidden)
        d_gh = d_out.new_empty(steps, batch, 3 * hidden)
        dh = torch.zeros_like(h0)
        for t in range(steps - 1, -1, -1):
            h_prev = out[t - 1] if t > 0 else h0
            r, z = rz[t, :, :hidden], rz[t, :, hidden:]
            dh = dh + d_out[t]
            dn = dh * (1.0 - z)
            d_pre_n = dn * (1.0 - n[t] * n[t])  # through tanh
            dz = dh * (h_prev - n[t])
            dr = d_pre_n * ghn[t]
            d_gi[t, :, :hidden] = dr * r * (1.0 - r)
            d_gi[t, :, hidden : 2 * hidden] = dz * z * (1.0 - z)
            d_gi[t, :, 2 * hidden :] = d_pre_n
            d_gh[t, :, : 2 * hidden] = d_gi[t, :, : 2 * hidden]
            d_gh[t, :, 2 * hidden :] = d_pre_n * r
            dh = torch.addmm(dh * z, d_gh[t], w_hh)  # dL/dh_{t-1}
        h_prev_all = torch.cat([h0.unsqueeze(0), out[:-1]], dim=0)  # (T, B, H)
        flat_gh = d_gh.reshape(-1, 3 * hidden)
        d_w_hh = flat_gh.t() @ h_prev_all.reshape(-1, hidden)  # (3H, H)
        d_b_hh = flat_gh.sum(0)
        return d_gi, dh, d_w_hh, d_b_hh


def _ptr(t: torch.Tensor) -> Any:
    return ctypes.cast(t.data_ptr(), gru_native.FLOAT_P)


class _NativeRecurrence(torch.autograd.Function):
    """_Recurrence computed by the compiled kernel (gru_kernel.c): the same function, the
    same saved tensors, without a Python-level op per time step."""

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


def gru_sequence(
    gru: nn.GRU, x: torch.Tensor, h0: torch.Tensor, native: bool | None = None
) -> torch.Tensor:
    """The output of `gru(x, h0)[0]` for a one-layer, batch-first, unidirectional nn.GRU.

    x (B, T, I), h0 (1, B, H) -> h (B, T, H). Outside autograd (inference, no_grad) and on
    CUDA (cuDNN's GRU: one fused kernel per sequence) it simply calls the module.
    `native`: use the compiled kernel (None: where it is available and the tensors are
    float32 on the CPU; True demands it).
    """
    if gru.num_layers != 1 or gru.bidirectional or not gru.batch_first or not gru.bias:
        raise ValueError("gru_sequence supports a one-layer, batch-first, biased, one-way GRU")
    if not torch.is_grad_enabled() or x.device.type == "cuda":
        return gru(x, h0)[0]  # outside autograd, or on a GPU: cuDNN's fused GRU
    w_ih, b_ih, w_hh, b_hh = (
        cast(torch.Tensor, getattr(gru, name))
        for name in ("weight_ih_l0", "bias_ih_l0", "weight_hh_l0", "bias_hh_l0")
    )
    gi = torch.addmm(b_ih, x.transpose(0, 1).reshape(-1, x.shape[-1]), w_ih.t())
    gi = gi.view(x.shape[1], x.shape[0], -1)  # (T, B, 3H)
    can = x.dtype == torch.float32 and x.device.type == "cpu"
    if native is None:
        native = can and gru_native.kernel() is not None
    elif native and not (can and gru_native.kernel() is not None):
        raise RuntimeError("the compiled GRU needs float32 CPU tensors and a C compiler")
    fn = _NativeRecurrence if native else _Recurrence
    out = fn.apply(gi, h0[0], w_hh, b_hh)  # (T, B, H)
    return out.transpose(0, 1)
