"""The biaxial (homogeneous spheroid) model: limits, vectorisation, state."""

from __future__ import annotations

import math

import numpy as np
import pytest

import solver
from solver.biaxial import axial_stretch, reduced_energy


@pytest.mark.parametrize("beta", [0.0, 1.0, 4.0, 12.0])
def test_small_deformation_law_of_the_paper(beta):
    alpha = 1e-5
    d = solver.biaxial_aspect_ratio(alpha, beta)
    assert (d - 1.0) / alpha == pytest.approx(1.0 / (10.0 + 8.0 * beta), rel=1e-4)


@pytest.mark.parametrize("beta", [0.0, 2.0])
def test_large_deformation_asymptote(beta):
    alpha = 1e8
    d = float(solver.biaxial_aspect_ratio(alpha, beta))
    asymptote = math.sqrt(alpha / 5.0) - 3.0 * math.pi * beta / 16.0
    # next-order terms are O(1/sqrt(alpha)) relative to d
    assert d == pytest.approx(asymptote, rel=1e-3)


def test_vectorised_and_broadcast():
    alphas = np.array([[0.0], [5.0], [50.0]])
    betas = np.array([0.0, 1.0, 8.0])
    d = solver.biaxial_aspect_ratio(alphas, betas)
    assert d.shape == (3, 3)
    assert np.all(d[0] == 1.0)
    assert np.all(np.diff(d, axis=0) > 0)  # more load, more stretch
    assert np.all(np.diff(d[1:], axis=1) < 0)  # surface energy resists
    assert d[2, 1] == pytest.approx(float(solver.biaxial_aspect_ratio(50.0, 1.0)), rel=1e-14)


def test_is_the_energy_minimum():
    alpha, beta = 30.0, 2.0
    lam = float(axial_stretch(alpha, beta))
    e0 = reduced_energy(lam, alpha, beta)
    for dl in (-1e-3, 1e-3):
        assert reduced_energy(lam + dl, alpha, beta) > e0


def test_state_is_consistent():
    st = solver.biaxial_state(20.0, 1.0)
    assert st.mesh == "biaxial"
    assert st.aspect_ratio == pytest.approx(st.d_max / st.d_min)
    assert st.aspect_ratio == pytest.approx(float(solver.biaxial_aspect_ratio(20.0, 1.0)))
    r, z = st.contour_rz[:, 0], st.contour_rz[:, 1]
    assert (r[0], z[-1]) == (0.0, 0.0)
    assert np.allclose((2 * r / st.d_min) ** 2 + (2 * z / st.d_max) ** 2, 1.0)
    # incompressible spheroid: (d_max / 2) (d_min / 2)**2 = 1
    assert st.d_max * st.d_min**2 / 8.0 == pytest.approx(1.0)
    assert st.volume == pytest.approx(4.0 * math.pi / 3.0)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_rejects_invalid_loads(bad):
    with pytest.raises(ValueError, match="alpha"):
        solver.biaxial_aspect_ratio(bad, 1.0)
    with pytest.raises(ValueError, match="beta"):
        solver.biaxial_aspect_ratio(1.0, bad)
