"""StackedControllers: the control steps of several of ours' policies as one batched step."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from langpolicy.policy.gru import gru_cell
from langpolicy.policy.model import LanguagePolicy
from langpolicy.policy.normalize import Normalizer
from langpolicy.policy.runtime import bounds_of


def _stack(tensors: Sequence[torch.Tensor]) -> torch.Tensor:
    return torch.stack([t.detach() for t in tensors])


class StackedControllers:
    """The members' weights stacked on a leading member axis M, so that one control step of
    all of them is a handful of batched products instead of M separate module calls: the
    same function as M calls of `LanguagePolicy.act` (tests/policy/test_ensemble.py), about
    M times fewer PyTorch calls. Built from members with the same layer sizes, each keeping
    its own normalizer, phase bounds and weights; policy.runtime runs its `cell`.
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
        self.normalizer = Normalizer(ctrl[0].n_dof)  # each member's range, stacked (M, D)
        self.normalizer.low = _stack([m.normalizer.low for m in members])
        self.normalizer.high = _stack([m.normalizer.high for m in members])
        self.bounds = bounds_of([(m.config, m.monotone_phase) for m in members])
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
    def cell(
        self, r: torch.Tensor, hidden: torch.Tensor, e: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """r (M, D) normalized, hidden (M, H), e (M, E) -> w (M, D*B), phi (M,), new hidden
        (M, H): a policy.runtime.Cell."""
        gi = torch.baddbmm(self.b_ih.unsqueeze(-1), self.w_ih, r.unsqueeze(-1)).squeeze(-1)
        gh = torch.baddbmm(self.b_hh.unsqueeze(-1), self.w_hh, hidden.unsqueeze(-1)).squeeze(-1)
        hidden = gru_cell(gi, gh, hidden)  # (M, H)
        x = torch.cat([hidden, e], dim=-1)
        w = self._mlp(self.f_w, x)  # (M, D*B)
        phi = torch.sigmoid(self._mlp(self.f_phi, x)).squeeze(-1)  # (M,)
        return w, phi, hidden
