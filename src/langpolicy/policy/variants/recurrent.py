"""RecurrentStack: the 3-layer LSTM (32/16/8 units) that predicts r_{t+1} and a phase."""

from __future__ import annotations

import itertools

import torch
from torch import nn

from langpolicy.constants import N_DOF

RECURRENT_UNITS: tuple[int, ...] = (32, 16, 8)
"""Units of the three stacked LSTMs (the reference's Full RNN baseline)."""
LSTMState = list[tuple[torch.Tensor, torch.Tensor]]
"""Per layer (h, c), each (1, B, units)."""


class RecurrentStack(nn.Module):
    """x_t -> LSTM(32) -> LSTM(16) -> LSTM(8) -> (r_{t+1} (D), phi_t = sigmoid(.)).

    The phase head exists for the runner's stop rule (a sub-task ends at phi >= 0.95); it is
    trained on phi*_t = t / (T - 1) like ours' f_phi.
    """

    def __init__(
        self, n_in: int, n_out: int = N_DOF, units: tuple[int, ...] = RECURRENT_UNITS
    ) -> None:
        super().__init__()
        widths = (n_in, *units)
        self.layers = nn.ModuleList(
            nn.LSTM(a, b, batch_first=True) for a, b in itertools.pairwise(widths)
        )
        self.next = nn.Linear(units[-1], n_out)
        self.phase = nn.Linear(units[-1], 1)

    def forward(
        self, x: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, LSTMState]:
        """x (B, T, I) -> next (B, T, D), phi (B, T), the new state (zeros when None)."""
        new: LSTMState = []
        h = x
        for k, lstm in enumerate(self.layers):
            h, hc = lstm(h, None if state is None else state[k])  # (B, T, units_k)
            new.append(hc)
        return self.next(h), torch.sigmoid(self.phase(h)).squeeze(-1), new
