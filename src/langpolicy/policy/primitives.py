"""Motor primitives: the RBF basis H(phi) and r = H(phi) w^T (paper section 3.3)."""

from __future__ import annotations

import torch
from torch import nn

N_BASIS = 11
"""B, RBF kernels per DOF."""
BASIS_VARIANCE = 0.012
"""The paper's sigma (used as a variance: exp(-(x - mu)^2 / (2 sigma)))."""
BASIS_END = 1.01
"""Kernel centres are evenly spaced on [0, 1.01], as the released model."""


class MotorPrimitive(nn.Module):
    """Evaluates trajectories from primitive weights: r(phi) = H(phi) w^T per DOF."""

    centres: torch.Tensor

    def __init__(
        self, n_dof: int, n_basis: int = N_BASIS, variance: float = BASIS_VARIANCE
    ) -> None:
        super().__init__()
        self.n_dof, self.n_basis, self.variance = n_dof, n_basis, variance
        self.register_buffer("centres", torch.linspace(0.0, BASIS_END, n_basis))

    def basis(self, phi: torch.Tensor) -> torch.Tensor:
        """Phi_mu(phi) = exp(-(phi - mu)^2 / (2 sigma)): (...,) -> (..., B)."""
        return torch.exp(-((phi.unsqueeze(-1) - self.centres) ** 2) / (2.0 * self.variance))

    def forward(self, phi: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """r = H(phi) w^T.

        phi: (..., P) phases at which to evaluate; w: (..., D * B) weights.
        Returns (..., P, D).
        """
        h = self.basis(phi)  # (..., P, B)
        w = w.unflatten(-1, (self.n_dof, self.n_basis))  # (..., D, B)
        return torch.einsum("...pb,...db->...pd", h, w)
