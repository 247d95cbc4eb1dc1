"""StackedControllers: the control steps of several of ours' policies as one batched step."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from langpolicy.policy.model import LanguagePolicy


def _stack(tensors: Sequence[torch.Tensor]) -> torch.Tensor:
    return torch.stack([t.detach() for t in tensors])


class StackedControllers:
    """The members' weights stacked on a leading member axis M, so that one control step of
    all of them is a handful of batched products instead of M separate module calls: the
    same arithmetic as M calls of `LanguagePolicy.act` (tests/policy/test_ensemble.py),
    about M times fewer PyTorch calls. Built from members with the same layer sizes, each
    keeping its own normalizer, phase floor and weights.
    """

    def __init__(self, members: Sequence[LanguagePolicy]) -> None:
        ctrl = [m.controller for m in members]
        grus = [c.gru for c in ctrl]
        self.w_ih, self.w_hh, self.b_ih, self.b_hh = (
            _stack([g.get_parameter(name) for g in grus])  # (M, 3H, D), (M, 3H, H), (M, 3H) x 2
            for name in ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0")
        )
        self.f_w = self._layers([c.f_w for c in ctrl])
        self.f_phi = self._layers([c.f_phi for c in ctrl])
        self.low = _stack([m.normalizer.low for m in members])  # (M, D)
        self.high = _stack([m.normalizer.high for m in members])
        self.floor = torch.tensor([m.phase_floor for m in members])  # (M,)
        self.ceiling = torch.tensor([m.phase_ceiling for m in members])  # (M,), 0: no limit
        self.monotone = torch.tensor([m.monotone_phase for m in members])  # (M,)
        self.primitive = ctrl[0].primitive

    @staticmethod
    def _layers(mlps: Sequence[nn.Sequential]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        linears = [[m for m in seq if isinstance(m, nn.Linear)] for seq in mlps]
        return [
            (_stack([lin[i].weight for lin in linears]), _stack([lin[i].bias for lin in linears]))
            for i in range(len(linears[0]))
        ]

    @staticmethod
    def _mlp(layers: list[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor) -> torch.Tensor:
        """x (M, I) through M stacked ReLU MLPs -> (M, O)."""
        for i, (w, b) in enumerate(layers):
            x = torch.baddbmm(b.unsqueeze(-1), w, x.unsqueeze(-1)).squeeze(-1)
            if i < len(layers) - 1:
                x = torch.relu(x)
        return x

    @torch.no_grad()
    def step(
        self,
        state: torch.Tensor,
        hidden: torch.Tensor,
        e: torch.Tensor,
        delta: torch.Tensor,
        phi_prev: torch.Tensor | None,
        horizon: int,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """state (D,) raw, hidden (M, H), e (M, E), delta (M,), phi_prev (M,) or None ->
        targets (M, D) raw, phi (M,), trajectories (M, P, D) raw, new hidden (M, H)."""
        r = 2.0 * (state.unsqueeze(0) - self.low) / (self.high - self.low) - 1.0  # (M, D)
        gi = torch.baddbmm(self.b_ih.unsqueeze(-1), self.w_ih, r.unsqueeze(-1)).squeeze(-1)
        gh = torch.baddbmm(self.b_hh.unsqueeze(-1), self.w_hh, hidden.unsqueeze(-1)).squeeze(-1)
        i_r, i_z, i_n = gi.chunk(3, dim=-1)
        h_r, h_z, h_n = gh.chunk(3, dim=-1)
        reset = torch.sigmoid(i_r + h_r)
        update = torch.sigmoid(i_z + h_z)
        hidden = (1.0 - update) * torch.tanh(i_n + reset * h_n) + update * hidden  # (M, H)
        x = torch.cat([hidden, e], dim=-1)
        w = self._mlp(self.f_w, x)  # (M, D*B)
        phi = torch.sigmoid(self._mlp(self.f_phi, x)).squeeze(-1)  # (M,)
        if phi_prev is not None:  # ours' monotone phase, per member
            floor = phi_prev + self.floor * delta
            bounded = torch.maximum(phi, floor)
            capped = torch.minimum(bounded, phi_prev + self.ceiling * delta)
            bounded = torch.where(self.ceiling > 0, capped, bounded)
            phi = torch.where(self.monotone, bounded, phi)
        nxt = self.primitive((phi + delta).unsqueeze(-1), w).squeeze(-2)  # (M, D)
        steps = torch.linspace(0.0, 1.0, horizon).unsqueeze(0)  # (1, P)
        phases = phi.unsqueeze(-1) + (1.0 - phi.unsqueeze(-1)) * steps  # (M, P)
        traj = self.primitive(phases, w)  # (M, P, D)
        span = (self.high - self.low) / 2.0
        return (
            (nxt + 1.0) * span + self.low,
            phi,
            (traj + 1.0) * span.unsqueeze(1) + self.low.unsqueeze(1),
            hidden,
        )
