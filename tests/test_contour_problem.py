"""The contour fit's fast parts against their references: the clamped spline against SciPy's,
the analytic pose derivatives against finite differences, the Schur-reduced shifts against the
dense normal equations."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

import solver
from sdt_pipeline.fit.contour_model import (
    apparent_outline,
    distances_and_obliqueness,
    pose_derivatives,
)
from sdt_pipeline.fit.contour_problem import NormalEquations

OUTLINE = apparent_outline(
    solver.load_table().contour(110.0, 4.5), R0_um=800.0, pixel_size_um=2.3, refractive_index=1.3
)


def _points(rng, n=300, centre=(400.0, 800.0), theta=0.02):
    phi = rng.uniform(0, 2 * np.pi, n)
    folded = np.abs(np.arctan2(np.abs(np.sin(phi)), np.cos(phi)))
    folded = np.where(folded > np.pi / 2, np.pi - folded, folded)
    rho = OUTLINE.spline(folded) + rng.normal(0, 2.0, n)
    along, across = rho * np.cos(phi), rho * np.sin(phi)
    s, c = np.sin(theta), np.cos(theta)
    return np.column_stack([centre[0] + along * s - across * c, centre[1] + along * c + across * s])


def test_clamped_spline_is_scipys():
    ref = CubicSpline(OUTLINE.phi, OUTLINE.rho, bc_type="clamped")
    t = np.random.default_rng(0).uniform(0, np.pi / 2, 500)
    value, slope = OUTLINE.spline.value_and_slope(t)
    assert np.allclose(value, ref(t), atol=1e-9) and np.allclose(slope, ref(t, 1), atol=1e-8)
    assert np.allclose(OUTLINE.spline.derivatives(t)[2], ref(t, 2), atol=1e-6)


def test_pose_derivatives_are_the_finite_differences():
    rng = np.random.default_rng(1)
    pts, pose, o = _points(rng), np.array([400.3, 799.6, 0.021]), -0.7

    def resid(p):
        r, obl = distances_and_obliqueness(OUTLINE, pts, p[:2], p[2])
        return r - o * obl

    analytic = pose_derivatives(OUTLINE, pts, pose[:2], pose[2], o)
    for j, h in enumerate((1e-5, 1e-5, 1e-8)):
        step = np.zeros(3)
        step[j] = h
        fd = (resid(pose + step) - resid(pose - step)) / (2 * h)
        # |sin 2 eta| has kinks: points within a step of one differ, the rest agree
        close = np.isclose(analytic[:, j], fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
        assert close.mean() > 0.98


def test_schur_shift_is_the_dense_normal_equations():
    rng = np.random.default_rng(2)
    nf, per, ns = 4, 50, 5
    Js, Jp = rng.normal(size=(nf * per, ns)), rng.normal(size=(nf * per, 3))
    frame = np.repeat(np.arange(nf), per)
    w = 0.9  # the offset prior's row (a calibrated prior's weight)
    J = np.zeros((nf * per + 1, ns + 3 * nf))
    J[:-1, :ns] = Js
    for j in range(3):
        J[np.arange(nf * per), ns + 3 * frame + j] = Jp[:, j]
    J[-1, 3] = w
    dr = rng.normal(size=nf * per + 1)
    dense = -np.linalg.solve(J.T @ J, J.T @ dr)[:ns]
    normal = NormalEquations(Js, Jp, frame, nf, w)
    assert np.allclose(normal.shift(dr), dense)
    assert np.allclose(normal.shared_inverse, np.linalg.inv(J.T @ J)[:ns, :ns])
