"""Control model: GRU over robot states, f_w, f_phi, f_delta -> motor primitive (3.3)."""

from __future__ import annotations

import torch
from torch import nn

from langpolicy.policy.gru import gru_sequence
from langpolicy.policy.primitives import MotorPrimitive

DELTA_SCALE = 0.05
"""delta_phi = DELTA_SCALE * sigmoid(.): demonstrations last 60-250 steps (1/T ~ 0.004-0.02)."""


def mlp(n_in: int, hidden: int, n_out: int, layers: int = 3) -> nn.Sequential:
    mods: list[nn.Module] = []
    width = n_in
    for _ in range(layers - 1):
        mods += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    mods.append(nn.Linear(width, n_out))
    return nn.Sequential(*mods)


class Controller(nn.Module):
    """h_t = GRU(r_t, h_{t-1}), h_{-1} = lift(r_0); (w_t, phi_t, delta_phi) =
    (f_w([h_t, e]), f_phi([h_t, e]), f_delta(e)); r_{t+1} = H(phi_t + delta_phi) w_t^T."""

    def __init__(
        self,
        n_dof: int,
        task_dim: int,
        hidden: int = 7,
        mlp_width: int = 77,
        n_basis: int = 11,
        detach_delta: bool = False,
    ) -> None:
        super().__init__()
        self.n_dof, self.hidden = n_dof, hidden
        self.detach_delta = detach_delta  # delta_phi learns from its own loss only
        self.gru = nn.GRU(n_dof, hidden, batch_first=True)
        # The paper sets h to r_0 (hidden = 7); a wider GRU starts from a learned lift of r_0.
        self.h0 = None if hidden == n_dof else nn.Linear(n_dof, hidden)
        self.f_w = mlp(hidden + task_dim, mlp_width, n_dof * n_basis)
        self.f_phi = mlp(hidden + task_dim, mlp_width, 1)
        self.f_delta = mlp(task_dim, mlp_width, 1, layers=2)
        self.primitive = MotorPrimitive(n_dof, n_basis)

    def initial_hidden(self, r0: torch.Tensor) -> torch.Tensor:
        """(B, D) normalized start state -> (1, B, H)."""
        h = r0 if self.h0 is None else torch.tanh(self.h0(r0))
        return h.unsqueeze(0)

    def heads(
        self, h: torch.Tensor, e: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """h (B, T, H), e (B, E) -> w (B, T, D*B), phi (B, T), delta_phi (B,)."""
        e_rep = e.unsqueeze(1).expand(-1, h.shape[1], -1)
        x = torch.cat([h, e_rep], dim=-1)
        w = self.f_w(x)
        phi = torch.sigmoid(self.f_phi(x)).squeeze(-1)
        return w, phi, self.delta_phi(e)

    def delta_phi(self, e: torch.Tensor) -> torch.Tensor:
        """The phase progression per step, from the task alone: e (B, E) -> (B,)."""
        return DELTA_SCALE * torch.sigmoid(self.f_delta(e)).squeeze(-1)

    def encode(self, states: torch.Tensor) -> torch.Tensor:
        """Normalized states (B, T, D) -> h (B, T, H), teacher-forced."""
        return gru_sequence(self.gru, states, self.initial_hidden(states[:, 0]))

    def forward(
        self, states: torch.Tensor, e: torch.Tensor, at: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Teacher-forced over a whole sequence of normalized states (B, T, D); the heads
        run at every step, or only at the steps `at` (B, M) where given.

        Returns next targets r_{t+1} (B, M, D), w (B, M, D*B), phi (B, M), delta (B,), with
        M = T without `at`.
        """
        h = self.encode(states)  # (B, T, H)
        if at is not None:
            h = torch.gather(h, 1, at.unsqueeze(-1).expand(-1, -1, h.shape[-1]))  # (B, M, H)
        w, phi, delta = self.heads(h, e)
        d = delta.detach() if self.detach_delta else delta
        nxt = self.primitive((phi + d.unsqueeze(-1)).unsqueeze(-1), w).squeeze(-2)
        return nxt, w, phi, delta

    def step(
        self, state: torch.Tensor, hidden: torch.Tensor, e: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One control step (O(1)): state (B, D), hidden (1, B, H) -> next target (B, D),
        w (B, D*B), phi (B,), delta (B,), new hidden."""
        h, hidden = self.gru(state.unsqueeze(1), hidden)  # (B, 1, H)
        w, phi, delta = self.heads(h, e)
        nxt = self.primitive((phi + delta.unsqueeze(-1)).unsqueeze(-1), w).squeeze(-2)
        return nxt[:, 0], w[:, 0], phi[:, 0], delta, hidden
