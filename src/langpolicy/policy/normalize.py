"""Per-DOF min-max normalizer; its statistics are saved inside every checkpoint."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from langpolicy.errors import InvalidInputError


class Normalizer(nn.Module):
    """Maps each DOF linearly from [low, high] (seen in training) to [-1, 1]."""

    low: torch.Tensor
    high: torch.Tensor

    def __init__(self, n_dof: int) -> None:
        super().__init__()
        self.register_buffer("low", -torch.ones(n_dof))
        self.register_buffer("high", torch.ones(n_dof))

    def fit(self, states: np.ndarray | torch.Tensor, margin: float = 0.05) -> Normalizer:
        """Set the range from training states (N, D), widened by `margin` of the span."""
        x = torch.as_tensor(np.asarray(states), dtype=torch.float32).reshape(-1, self.low.numel())
        if x.shape[0] == 0:
            raise InvalidInputError("cannot fit the normalizer on zero states")
        lo, hi = x.min(dim=0).values, x.max(dim=0).values
        span = (hi - lo).clamp(min=1e-3)
        self.low.copy_(lo - margin * span)
        self.high.copy_(hi + margin * span)
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Raw units (..., D) -> normalized (..., D)."""
        return 2.0 * (x - self.low) / (self.high - self.low) - 1.0

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        """Normalized (..., D) -> raw units (..., D)."""
        return (y + 1.0) / 2.0 * (self.high - self.low) + self.low
