"""Every candidate slot flattened into one vector (the no-attention inputs)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from langpolicy.errors import InvalidInputError

MAX_CANDIDATES = 6
"""Candidate slots per sample (= langpolicy.data.schema.MAX_CANDIDATES, kept here so that
the policy layer does not import the simulator)."""


def flatten_candidates(features: torch.Tensor, candidate_mask: torch.Tensor) -> torch.Tensor:
    """features (B, C, F), mask (B, C) -> (B, MAX_CANDIDATES * F): empty slots zeroed,
    fewer slots padded with zeros."""
    b, c, _ = features.shape
    if c > MAX_CANDIDATES:
        raise InvalidInputError(f"at most {MAX_CANDIDATES} candidate slots, got {c}")
    f = features * candidate_mask.unsqueeze(-1).to(features.dtype)
    f = F.pad(f, (0, 0, 0, MAX_CANDIDATES - c))  # (B, MAX, F)
    return f.reshape(b, -1)
