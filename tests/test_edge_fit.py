"""The edge fit's machinery: the pixel-grid evaluation of the blurred edge and its derivatives
(:func:`sdt_pipeline.image.edge_model.pixel_edge_grid`), the variable-projection Newton fit of
the profiles (``sdt_pipeline.image.edges._fit_profiles``) against a direct least-squares fit of
all four parameters, and the chords the profiles' thickness scale comes from."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

from sdt_pipeline.image import edges, profiles
from sdt_pipeline.image.edge_model import blurred_edge, pixel_edge_grid, pixel_edge_terms

T_PX = np.arange(-edges.PROFILE_IN_MAX_PX, edges.PROFILE_OUT_PX + 1).astype(np.float32)


def _random_edges(rng, m, *, sigma_min=0.15):
    u0 = rng.uniform(-5.0, 8.0, m) - T_PX[0]  # the edge anywhere near the window's middle
    return u0, rng.uniform(sigma_min, 5.0, m), rng.uniform(12.0, 1e3, m)


def _phi_integrand(w: float, k: float, x: float) -> float:
    return 2 * w ** (2 * k + 1) * np.exp(-0.5 * (x - w * w) ** 2) / np.sqrt(2 * np.pi)


def test_the_tabulated_phi_is_its_integral():
    # Φ_k(x) = ∫_0^∞ v^k φ(x − v) dv, at table nodes on both sides of the quadrature's end
    from scipy.integrate import quad

    from sdt_pipeline.image import edge_model

    x, tables = edge_model._phi_tables()
    for i in (0, 1500, 4000, 4365, 7000, 8500, 8508, 9990, 10500, 60000):  # x = 9: the worst
        for k in edge_model._ORDERS:  # v = w²: 2 w^(2k+1) φ(x − w²), smooth in w
            top = np.sqrt(max(x[i], 0.0) + 12.0)
            exact = quad(_phi_integrand, 0.0, top, args=(k, x[i]), epsabs=1e-14)[0]
            tolerance = 1e-9 if x[i] <= 12.0 else 2e-6  # beyond 12: the asymptotic series
            assert abs(tables[k][i] - exact) <= tolerance * max(1.0, abs(exact)), (x[i], k)


def test_pixel_edge_grid_is_blurred_edge_on_the_pixels():
    u0, sigma, rho = _random_edges(np.random.default_rng(1), 40)
    n = T_PX.size
    u = u0[:, None] - np.arange(n)[None, :]
    expected = blurred_edge(u, sigma[:, None], rho[:, None], pixel=1.0, derivatives=True)
    got = pixel_edge_grid(u0, sigma, rho, n)
    for q in range(3):  # the tables are single precision: ~1e-6 of the edge's height
        np.testing.assert_allclose(got[:, q], expected[q], rtol=1e-5, atol=2e-5)
    # in single precision, as the fit runs: the σ derivative now without cancellation
    got32 = pixel_edge_grid(*(v.astype(np.float32) for v in (u0, sigma, rho)), n)
    for q in range(3):
        np.testing.assert_allclose(got32[:, q], expected[q], rtol=1e-5, atol=1e-4)


def test_pixel_edge_grid_second_derivatives():
    u0, sigma, rho = _random_edges(np.random.default_rng(2), 30, sigma_min=0.3)
    n, eps = T_PX.size, 1e-2  # a step spanning table nodes: their kinks average out
    grid = pixel_edge_grid(u0, sigma, rho, n, second=True)
    d_u = (pixel_edge_grid(u0 + eps, sigma, rho, n) - pixel_edge_grid(u0 - eps, sigma, rho, n)) / (
        2 * eps
    )
    d_s = (pixel_edge_grid(u0, sigma + eps, rho, n) - pixel_edge_grid(u0, sigma - eps, rho, n)) / (
        2 * eps
    )
    np.testing.assert_allclose(grid[:, 3], d_u[:, 1], atol=1e-3)  # ∂²h/∂u²
    np.testing.assert_allclose(grid[:, 4], d_s[:, 1], atol=1e-3)  # ∂²h/∂u∂σ
    np.testing.assert_allclose(grid[:, 4], d_u[:, 2], atol=1e-3)  # … either way round
    np.testing.assert_allclose(grid[:, 5], d_s[:, 2], atol=1e-3)  # ∂²h/∂σ²


def test_residual_curvature_by_parts_is_the_direct_sum():
    rng = np.random.default_rng(3)
    u0, sigma, rho = (v.astype(np.float32) for v in _random_edges(rng, 30))
    n = T_PX.size
    r = rng.normal(size=(30, n)).astype(np.float32)
    _, at, x = pixel_edge_terms(u0, sigma, rho, n, second=True)
    by_parts = edges._residual_curvature(r, at, x, sigma)
    second = pixel_edge_grid(u0, sigma, rho, n, second=True)[:, 3:]
    for q in range(3):
        direct = (r.astype(float) * second[:, q]).sum(axis=1)
        np.testing.assert_allclose(by_parts[q], direct, atol=1e-4)


def _profiles(rng, m, *, noise=0.3):
    """Profiles of the model with known ``B, A, e, σ`` (ρ = 300 px) and Gaussian noise."""
    e = rng.uniform(-3.0, 6.0, m)
    sigma = rng.uniform(0.6, 3.0, m)
    base, amp = rng.uniform(10, 30, m), rng.uniform(8, 40, m)
    rho = np.full(m, 300.0)
    h = blurred_edge(e[:, None] - T_PX[None, :], sigma[:, None], rho[:, None], pixel=1.0)
    vals = base[:, None] + amp[:, None] * h + rng.normal(0, noise, h.shape)
    wts = np.ones_like(vals)
    wts[::5, :3] = 0.0  # some profiles short of data at their inner end
    start = edges._crossing_start(T_PX, vals.astype(np.float32), wts.astype(np.float32))
    return vals, wts, rho, start, np.column_stack([base, amp, e, sigma])


def _least_squares(vals, wts, rho, p0):
    """The four-parameter least-squares optimum of one profile, by scipy, to 1e-10."""

    def resid(p):
        h = blurred_edge(p[2] - T_PX.astype(float), p[3], rho, pixel=1.0)
        return (vals - p[0] - p[1] * h) * wts

    bounds = ([-np.inf, -np.inf, -np.inf, edges.SIGMA_MIN_PX], np.inf)
    return optimize.least_squares(resid, p0, bounds=bounds, xtol=1e-10, ftol=1e-12).x


def _fit(vals, wts, rho, start, init=None):
    f32 = np.float32
    return edges._fit_profiles(
        T_PX, vals.astype(f32), wts.astype(f32), rho.astype(f32), start, init
    )


def test_fit_reaches_the_least_squares_optimum():
    vals, wts, rho, start, truth = _profiles(np.random.default_rng(4), 24)
    params, resid, ok = _fit(vals, wts, rho, start)
    assert ok.all()
    best = np.array(
        [_least_squares(v, w, r, p) for v, w, r, p in zip(vals, wts, rho, truth, strict=True)]
    )
    # converged to the tolerance on the edge (Newton steps: far closer than it, mostly)
    np.testing.assert_allclose(params[:, 2], best[:, 2], atol=edges.LM_TOLERANCE_PX)
    assert np.median(np.abs(params[:, 2] - best[:, 2])) < 1e-3
    np.testing.assert_allclose(params[:, 3], best[:, 3], atol=0.05)
    np.testing.assert_allclose(params[:, :2], best[:, :2], rtol=1e-2)
    assert resid.shape == (24,) and np.all(resid < 0.5)  # the noise's 0.3, no worse
    # from another fit's parameters (a drop's second pass): the same optimum
    again, _, ok2 = _fit(vals, wts, rho, start, init=params.astype(float))
    assert ok2.all()
    np.testing.assert_allclose(again[:, 2], best[:, 2], atol=edges.LM_TOLERANCE_PX)


def test_reduced_gradient_and_hessian():
    vals, wts, rho, _, truth = _profiles(np.random.default_rng(9), 6)
    data = edges._ProfileData(T_PX, vals.astype(np.float32), wts.astype(np.float32), rho)
    # off the optimum, where the gradient is well above the cost's table noise
    e, sigma = truth[:, 2] + 0.3, truth[:, 3] * 1.2
    state = data.solve(None, e, sigma)
    cost, grad, hess = state[2], state[3:5], state[8:11]
    d = 2e-2

    def at(de=0.0, ds=0.0):
        return data.solve(None, e + de, sigma + ds)

    # the gradient is half the cost's descent direction
    np.testing.assert_allclose(grad[0], -(at(de=d)[2] - at(de=-d)[2]) / (4 * d), rtol=0.02)
    np.testing.assert_allclose(grad[1], -(at(ds=d)[2] - at(ds=-d)[2]) / (4 * d), rtol=0.02)
    # the Hessian (of half the cost) is the gradient's derivative, Gauss–Newton is not
    d_e, d_s = (
        (at(de=d)[3:5] - at(de=-d)[3:5]) / (2 * d),
        (at(ds=d)[3:5] - at(ds=-d)[3:5]) / (2 * d),
    )
    # each entry to 1 % of its scale (√(H_ii H_jj)); the Gauss–Newton matrix is farther off
    tol = 1e-2 * np.sqrt(np.abs(np.stack([hess[0] ** 2, hess[0] * hess[2], hess[2] ** 2])))
    numeric = -np.stack([d_e[0], d_s[0], d_s[1]])
    assert np.all(np.abs(hess - numeric) < tol)
    assert np.all(np.abs(-d_e[1] - hess[1]) < tol[1])  # symmetric
    assert np.any(np.abs(state[5:8] - numeric) > 3 * tol)
    assert np.all(cost > 0)


def test_a_profile_fit_does_not_depend_on_the_others():
    vals, wts, rho, start, _ = _profiles(np.random.default_rng(5), 30)
    params, resid, ok = _fit(vals, wts, rho, start)
    sub = np.arange(3, 30, 4)
    p_sub, r_sub, ok_sub = _fit(vals[sub], wts[sub], rho[sub], start[sub])
    np.testing.assert_array_equal(p_sub, params[sub])
    np.testing.assert_array_equal(r_sub, resid[sub])
    np.testing.assert_array_equal(ok_sub, ok[sub])


def test_a_profile_without_data_is_not_fitted():
    vals, wts, rho, start, _ = _profiles(np.random.default_rng(6), 4)
    wts[1] = 0.0
    with np.errstate(all="raise"):  # no division by its empty sums
        _, _, ok = _fit(vals, wts, rho, start)
    assert ok.tolist() == [True, False, True, True]


@pytest.mark.parametrize("seed", [7, 8])
def test_chords_at_the_profiles_lines_are_the_chords(seed):
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[:60, :80]
    mask = (rows - 30) ** 2 / 20**2 + (cols - 40) ** 2 / rng.uniform(15, 35) ** 2 < 1
    mask[rng.integers(0, 60, 5), rng.integers(0, 80, 5)] = True  # stray pixels widen a line
    line_row, line_col = rng.integers(0, 60, 50), rng.integers(0, 80, 50)
    along_row = rng.random(50) < 0.5

    def extent(m, line):  # first to last pixel of each line, the mask's extent along it
        first = np.argmax(m, axis=1)
        last = m.shape[1] - 1 - np.argmax(m[:, ::-1], axis=1)
        return np.where(m.any(axis=1), (last - first + 1) * 4, 0)[line]

    expected = np.where(along_row, extent(mask, line_row), extent(mask.T, line_col))
    got = profiles._chords_at(mask, 4, np.where(along_row, line_row, line_col), along_row)
    np.testing.assert_array_equal(got, expected)
