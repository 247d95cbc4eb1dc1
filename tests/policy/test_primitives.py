"""H(phi) w matches the RBF formula of the paper."""

from __future__ import annotations

import math

import torch

from langpolicy.policy.primitives import BASIS_END, BASIS_VARIANCE, N_BASIS, MotorPrimitive


def test_basis_is_the_papers_gaussian_with_centres_on_0_to_1_01() -> None:
    mp = MotorPrimitive(7)
    phi = torch.tensor([0.0, 0.37, 1.0])
    h = mp.basis(phi)
    assert h.shape == (3, N_BASIS)
    for i, p in enumerate(phi.tolist()):
        for b in range(N_BASIS):
            mu = BASIS_END * b / (N_BASIS - 1)
            expected = math.exp(-((p - mu) ** 2) / (2 * BASIS_VARIANCE))
            assert abs(float(h[i, b]) - expected) < 1e-6


def test_h_phi_w_equals_the_per_dof_weighted_sum_of_kernels() -> None:
    torch.manual_seed(0)
    mp = MotorPrimitive(7)
    w = torch.randn(2, 7 * N_BASIS)
    phi = torch.rand(2, 5)
    r = mp(phi, w)
    assert r.shape == (2, 5, 7)
    h = mp.basis(phi)  # (2, 5, B)
    for b in range(2):
        for p in range(5):
            for d in range(7):
                expected = sum(
                    float(h[b, p, k]) * float(w[b, d * N_BASIS + k]) for k in range(N_BASIS)
                )
                assert abs(float(r[b, p, d]) - expected) < 1e-5
