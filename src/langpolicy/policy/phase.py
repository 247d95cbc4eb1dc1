"""The phase phi in one place: its training targets phi* and its run-time bounds.

The stop rule that reads it (a sub-task ends at phi >= 0.95) is the runner's
(langpolicy.evaluate.protocol.ModulePolicy).
"""

from __future__ import annotations

import torch


def phase_targets(length: torch.Tensor, steps: int) -> torch.Tensor:
    """phi*_t = t / (T - 1), clamped to 1 on padding: lengths (B,) -> (B, steps)."""
    t = torch.arange(steps, device=length.device, dtype=torch.float32)
    phi = t.unsqueeze(0) / (length.to(t.dtype) - 1).clamp(min=1).unsqueeze(1)
    return phi.clamp(max=1.0)


class PhaseBounds:
    """The run-time phase of M policies (a deviation from the paper, see docs/policy.md):
    phi_prev + floor delta_phi <= phi_t [<= phi_prev + ceiling delta_phi where ceiling > 0],
    for the members whose `monotone` is True; the others keep their predicted phase.

    Where the demonstrations hold still (the pour) the state alone cannot tell the phase
    and the predicted phi can settle on a fixed point: the floor keeps it moving. Near the
    top of a pour the predicted phase can jump: the ceiling keeps it from racing ahead.
    """

    def __init__(self, floor: list[float], ceiling: list[float], monotone: list[bool]) -> None:
        self.floor = torch.tensor(floor)  # (M,)
        self.ceiling = torch.tensor(ceiling)  # (M,), 0: no limit
        self.monotone = torch.tensor(monotone)  # (M,)

    def __call__(
        self, phi: torch.Tensor, phi_prev: torch.Tensor | None, delta: torch.Tensor
    ) -> torch.Tensor:
        """phi (M,) predicted, phi_prev (M,) (None at a sub-task's first step), delta (M,)
        -> the phase the policy acts on (M,)."""
        if phi_prev is None:
            return phi
        bounded = torch.maximum(phi, phi_prev + self.floor * delta)
        capped = torch.minimum(bounded, phi_prev + self.ceiling * delta)
        bounded = torch.where(self.ceiling > 0, capped, bounded)
        return torch.where(self.monotone, bounded, phi)
