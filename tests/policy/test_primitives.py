"""H(phi) w matches the RBF formula of the paper."""

from __future__ import annotations

import math

import pytest
import torch

from langpolicy.policy.primitives import N_BASIS, MotorPrimitive

# The paper's basis (section 3.3 and its released model; docs/policy.md's table): B = 11
# Gaussian kernels per DOF, sigma = 0.012 used as a variance, centres evenly spaced on [0, 1.01].
PAPER_B = 11
PAPER_SIGMA = 0.012
PAPER_END = 1.01


def test_the_basis_constants_are_the_papers() -> None:
    mp = MotorPrimitive(7)
    assert N_BASIS == PAPER_B and mp.n_basis == PAPER_B
    assert mp.variance == PAPER_SIGMA
    want = [PAPER_END * b / (PAPER_B - 1) for b in range(PAPER_B)]
    assert mp.centres.tolist() == pytest.approx(want, abs=1e-7)
    assert mp.centres[1].item() == pytest.approx(0.101, abs=1e-7)  # 1.01 / 10 by hand


def test_basis_is_the_papers_gaussian_with_centres_on_0_to_1_01() -> None:
    mp = MotorPrimitive(7)
    phi = torch.tensor([0.0, 0.37, 1.0])
    h = mp.basis(phi)
    assert h.shape == (3, PAPER_B)
    for i, p in enumerate(phi.tolist()):
        for b in range(PAPER_B):
            mu = PAPER_END * b / (PAPER_B - 1)
            expected = math.exp(-((p - mu) ** 2) / (2 * PAPER_SIGMA))
            assert abs(float(h[i, b]) - expected) < 1e-6


def test_hand_computed_kernel_values() -> None:
    h = MotorPrimitive(1).basis(torch.tensor([0.0, 0.101, 0.0505]))
    assert h[0, 0].item() == pytest.approx(1.0)  # on its centre
    assert h[1, 1].item() == pytest.approx(1.0)
    # one centre spacing away: exp(-0.101^2 / 0.024) = exp(-0.42504...) = 0.65374...
    assert h[0, 1].item() == pytest.approx(0.653743, abs=1e-5)
    # half-way between two centres both kernels read exp(-0.0505^2 / 0.024) = 0.89919...
    assert h[2, 0].item() == pytest.approx(0.899190, abs=1e-5)
    assert h[2, 1].item() == pytest.approx(0.899190, abs=1e-5)
    assert h[0, 10].item() < 1e-10  # the last centre (1.01) is far from phi = 0


def test_a_one_hot_weight_reproduces_its_kernel_on_its_dof() -> None:
    mp = MotorPrimitive(2)
    w = torch.zeros(2 * PAPER_B)
    w[PAPER_B + 3] = 2.0  # DOF 1, kernel 3 (centre 0.303)
    r = mp(torch.tensor([0.303, 0.5]), w)
    assert r.shape == (2, 2)
    assert r[:, 0].tolist() == [0.0, 0.0]
    assert r[0, 1].item() == pytest.approx(2.0)
    assert r[1, 1].item() == pytest.approx(2 * math.exp(-(0.197**2) / 0.024), abs=1e-6)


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
