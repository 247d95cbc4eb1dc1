"""Control model: GRU over robot states, f_w, f_phi, f_delta -> motor primitive (3.3)."""

from __future__ import annotations

import torch
from torch import nn

from langpolicy.policy.gru import gru_sequence
from langpolicy.policy.outputs import ControlOutputs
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


class RecurrentController(nn.Module):
    """What ours' controller and the FF-step ablation's share: h_t = GRU(r_t, h_{t-1}) from
    h_{-1} = lift(r_0); a plan p_t = f_plan([h_t, e]) (the subclass's head, registered under
    its own name); phi_t = sigmoid(f_phi([h_t, e])); delta_phi = f_delta(e).

    The modules are made in this order (gru, h0, the plan head, f_phi, f_delta), so that a
    seeded model draws the same initial weights as before the split.
    """

    def __init__(
        self, n_dof: int, task_dim: int, hidden: int, mlp_width: int, plan: str, plan_dim: int
    ) -> None:
        super().__init__()
        self.n_dof, self.hidden = n_dof, hidden
        self.gru = nn.GRU(n_dof, hidden, batch_first=True)
        # The paper sets h to r_0 (hidden = 7); a wider GRU starts from a learned lift of r_0.
        self.h0 = None if hidden == n_dof else nn.Linear(n_dof, hidden)
        self._plan = plan
        self.add_module(plan, mlp(hidden + task_dim, mlp_width, plan_dim))
        self.f_phi = mlp(hidden + task_dim, mlp_width, 1)
        self.f_delta = mlp(task_dim, mlp_width, 1, layers=2)

    def initial_hidden(self, r0: torch.Tensor) -> torch.Tensor:
        """(B, D) normalized start state -> (1, B, H)."""
        h = r0 if self.h0 is None else torch.tanh(self.h0(r0))
        return h.unsqueeze(0)

    def delta_phi(self, e: torch.Tensor) -> torch.Tensor:
        """The phase progression per step, from the task alone: e (B, E) -> (B,)."""
        return DELTA_SCALE * torch.sigmoid(self.f_delta(e)).squeeze(-1)

    def heads(self, h: torch.Tensor, e: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """h (B, T, H), e (B, E) -> plan (B, T, P), phi (B, T)."""
        x = torch.cat([h, e.unsqueeze(1).expand(-1, h.shape[1], -1)], dim=-1)
        plan = self.get_submodule(self._plan)(x)
        return plan, torch.sigmoid(self.f_phi(x)).squeeze(-1)

    def encode(self, states: torch.Tensor) -> torch.Tensor:
        """Normalized states (B, T, D) -> h (B, T, H), teacher-forced."""
        return gru_sequence(self.gru, states, self.initial_hidden(states[:, 0]))

    def forward(
        self, states: torch.Tensor, e: torch.Tensor, at: torch.Tensor | None = None
    ) -> ControlOutputs:
        """Teacher-forced over a whole sequence of normalized states (B, T, D); the heads
        run at every step, or only at the steps `at` (B, M) where given (M = T without)."""
        h = self.encode(states)  # (B, T, H)
        if at is not None:
            h = torch.gather(h, 1, at.unsqueeze(-1).expand(-1, -1, h.shape[-1]))  # (B, M, H)
        plan, phi = self.heads(h, e)
        return self.outputs(plan, phi, self.delta_phi(e))

    def outputs(self, plan: torch.Tensor, phi: torch.Tensor, delta: torch.Tensor) -> ControlOutputs:
        """The teacher-forced outputs from the plan (B, M, P), phi (B, M), delta (B,)."""
        raise NotImplementedError

    def cell(
        self, r: torch.Tensor, hidden: torch.Tensor, e: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One control step (O(1)): r (B, D) normalized, hidden (1, B, H), e (B, E) ->
        plan (B, P), phi (B,), new hidden (policy.runtime.Cell)."""
        h, hidden = self.gru(r.unsqueeze(1), hidden)  # (B, 1, H)
        plan, phi = self.heads(h, e)
        return plan[:, 0], phi[:, 0], hidden


class Controller(RecurrentController):
    """Ours: the plan is the motor primitive's weights w_t = f_w([h_t, e]), and
    r_{t+1} = H(phi_t + delta_phi) w_t^T."""

    f_w: nn.Sequential

    def __init__(
        self,
        n_dof: int,
        task_dim: int,
        hidden: int = 7,
        mlp_width: int = 77,
        n_basis: int = 11,
        detach_delta: bool = False,
    ) -> None:
        super().__init__(n_dof, task_dim, hidden, mlp_width, "f_w", n_dof * n_basis)
        self.detach_delta = detach_delta  # delta_phi learns from its own loss only
        self.primitive = MotorPrimitive(n_dof, n_basis)

    def outputs(self, plan: torch.Tensor, phi: torch.Tensor, delta: torch.Tensor) -> ControlOutputs:
        d = delta.detach() if self.detach_delta else delta
        nxt = self.primitive((phi + d.unsqueeze(-1)).unsqueeze(-1), plan).squeeze(-2)
        return ControlOutputs(nxt, phi, delta, w=plan)
