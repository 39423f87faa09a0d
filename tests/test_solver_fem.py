"""Real DOLFINx solves of the spinning bead on coarse meshes."""

from __future__ import annotations

import math

import numpy as np
import pytest

import solver

pytestmark = pytest.mark.fem


def exact_small_strain_slope(beta: float) -> float:
    """(d - 1) / alpha of the incompressible neo-Hookean sphere to first order in alpha.

    Kelvin's tidal response (Love number h2 = 5 rho g R / (19 mu) without self-gravity) to the
    P2 part of the centrifugal potential, plus the surface-energy stiffness (n-1)(n+2) beta = 4
    beta of the P2 mode: d - 1 = alpha / (38/5 + 8 beta).
    """
    return 1.0 / (38.0 / 5.0 + 8.0 * beta)


@pytest.mark.parametrize("beta", [0.0, 1.0, 4.0])
def test_small_strain_limit_matches_kelvin(beta):
    alpha = 0.01
    st = solver.solve_state(alpha, beta, mesh="coarse")
    slope = (st.aspect_ratio - 1.0) / alpha
    assert slope == pytest.approx(exact_small_strain_slope(beta), rel=5e-3)
    # the paper's biaxial law is measurably different (stiffer elastic mode 10 vs 38/5)
    assert abs(slope * (10.0 + 8.0 * beta) - 1.0) > 0.05


def test_volume_conserved_and_d_monotonic():
    alphas = [0.0, 2.0, 8.0, 20.0, 50.0, 100.0]
    states = solver.sweep(1.0, alphas, mesh="coarse")
    v_ref = states[0].volume
    assert v_ref == pytest.approx(4.0 * math.pi / 3.0, rel=1e-5)
    for st in states:
        assert st.volume == pytest.approx(v_ref, rel=1e-6)
    d = np.array([st.aspect_ratio for st in states])
    assert np.all(np.diff(d) > 0)
    assert d[0] == pytest.approx(1.0, abs=1e-6)
    st = states[-1]
    assert st.aspect_ratio == pytest.approx(st.d_max / st.d_min)
    assert st.contour_rz[0, 0] == 0.0 and st.contour_rz[0, 1] == pytest.approx(st.d_max / 2)
    assert st.contour_rz[-1, 1] == pytest.approx(0.0, abs=1e-14)
    assert st.contour_rz[-1, 0] == pytest.approx(st.d_min / 2)


def test_sweep_keeps_input_order_and_matches_single_solve():
    states = solver.sweep(2.0, [30.0, 5.0], mesh="coarse")
    assert [st.alpha for st in states] == [30.0, 5.0]
    single = solver.solve_state(5.0, 2.0, mesh="coarse")
    assert single.aspect_ratio == pytest.approx(states[1].aspect_ratio, rel=1e-9)


def test_invalid_inputs_raise():
    with pytest.raises(ValueError, match="alpha"):
        solver.sweep(1.0, [-1.0], mesh="coarse")
    with pytest.raises(ValueError, match="mesh"):
        solver.solve_state(1.0, 1.0, mesh="huge")
    with pytest.raises(ValueError, match="law"):
        solver.solve_state(1.0, 1.0, law="hooke", mesh="coarse")
