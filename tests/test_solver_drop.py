"""The rotating liquid drop (solver.drop, solver.drop_model): limits, an independent
integration, the inverse, the lookup tables, the forward model and ``sdt-model drop``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import solver
from sdt_pipeline.cli.model import main
from solver.drop import (
    ALPHA_MAX,
    alpha_for_aspect_ratio,
    aspect_ratio_for_bond,
    drop_for_aspect_ratio,
    drop_profile,
    gamma_from_shape,
    volume_over_r3,
    vonnegut_factor,
    vonnegut_gamma,
)
from solver.drop_model import DropModel

SPHERE_VOLUME = 4.0 * math.pi / 3.0


def _by_quad_in_r(alpha: float) -> tuple[float, float, float]:
    """Half-length, volume and rho by scipy ``quad`` in R (a third, separate formulation):
    dX/dR = tan(phi) with sin(phi) = h = R - alpha R**3 and 1 - h = (rho - R) q(R)."""
    rho = brentq(lambda r: alpha * r**3 - r + 1.0, 1.0, 1.5, xtol=1e-15)

    def tan_phi_times_sqrt(r):  # tan(phi) * sqrt(rho - R): smooth on [0, rho]
        h = r - alpha * r**3
        q = 1.0 / rho - alpha * r * (rho + r)
        return h / math.sqrt((1.0 + h) * q)

    opts = {"weight": "alg", "wvar": (0.0, -0.5), "epsabs": 0.0, "epsrel": 1e-13}
    half = quad(tan_phi_times_sqrt, 0.0, rho, **opts)[0]
    vol = 2 * math.pi * quad(lambda r: r * r * tan_phi_times_sqrt(r), 0.0, rho, **opts)[0]
    return half, vol, rho


# --- limits ------------------------------------------------------------------------------------


def test_sphere_limit():
    s = drop_profile(0.0)
    assert s.method == "ode"
    assert s.aspect_ratio == pytest.approx(1.0, abs=1e-12)
    assert s.volume == pytest.approx(SPHERE_VOLUME, rel=1e-12)
    assert s.arc_length == pytest.approx(math.pi / 2, rel=1e-12)
    r, z = s.contour_rz.T
    assert np.max(np.abs(np.hypot(r, z) - 1.0)) < 1e-11  # the unit circle (units of b)
    # alpha -> 0: L/D -> 1 and V -> 4 pi b**3 / 3 continuously, f diverges like 1 / (2 alpha)
    small = drop_profile(1e-7)
    assert small.aspect_ratio - 1 == pytest.approx(1e-7, rel=1e-5)
    assert small.volume == pytest.approx(SPHERE_VOLUME, rel=1e-6)
    assert small.vonnegut_factor * 2e-7 == pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize("gap", [1e-12, 1e-30, 1e-100])
def test_vonnegut_limit_cylinder(gap):
    s = drop_profile(alpha_gap=gap)
    assert s.method == "first-integral"
    assert s.alpha == pytest.approx(ALPHA_MAX, rel=1e-11)
    # r -> 3b/2 and f -> 1 like sqrt(gap): 3/2 - rho = (9/4) sqrt(gap), f - 1 = 2 (3/2 - rho)
    assert 1.5 - s.equatorial_radius == pytest.approx(2.25 * math.sqrt(gap), rel=1e-5, abs=1e-15)
    assert s.vonnegut_factor - 1 == pytest.approx(4.5 * math.sqrt(gap), rel=1e-5, abs=1e-15)
    # long drops: V = pi r**2 L - 4 pi r**3 / 3 (derived in docs/drop.md), exponentially exact
    asymptote = 2 * math.pi * s.aspect_ratio - 4 * math.pi / 3
    assert s.volume_over_r3 == pytest.approx(asymptote, rel=1e-5 if gap > 1e-20 else 1e-12)


def test_long_drop_closed_forms():
    # the alpha = 4/27 separatrix integrates in closed form (docs/drop.md): for long drops
    # L/D = -ln(81 gap / 4) / (2 sqrt 3) + 2C/3 and f - 1 = K exp(-sqrt(3) L/D), K = exp(2C/sqrt 3)
    s3 = math.sqrt(3.0)
    c = 3 - 1.5 * s3 + s3 * math.log(6 * (2 - s3))
    for gap in (1e-20, 1e-40):
        s = drop_profile(alpha_gap=gap, n_points=2)
        expected = -math.log(20.25 * gap) / (2 * s3) + 2 * c / 3
        assert s.aspect_ratio == pytest.approx(expected, rel=1e-9)
    for x, rel in ((8.0, 1e-4), (12.0, 1e-6)):  # corrections ~ exp(-sqrt(3) L/D)
        expected = math.exp(2 * c / s3 - s3 * x)
        assert float(vonnegut_factor(x)) - 1 == pytest.approx(expected, rel=rel)


def test_vonnegut_limit_from_the_ode():
    s = drop_profile(alpha_gap=1e-8, method="ode")
    assert s.equatorial_radius == pytest.approx(1.5 - 2.25e-4, abs=1e-6)
    assert vonnegut_factor(50.0) == pytest.approx(1.0, abs=1e-15)
    model = DropModel(Gamma_N_m=1e-4, delta_rho_kg_m3=300.0, radius_m=1e-3)
    long = model.predict(150.0)  # bond 67.5, L/D ~ 11: Gamma = delta_rho omega**2 r**3 / 4
    assert long.aspect_ratio > 9
    raw = vonnegut_gamma(diameter_m=long.diameter_m, omega_rad_s=150.0, delta_rho_kg_m3=300.0)
    assert raw == pytest.approx(1e-4, rel=1e-6)


@pytest.mark.parametrize("alpha", [1e-5, 1e-4, 1e-3])
def test_taylor_small_deformation(alpha):
    s = drop_profile(alpha)
    deformation = (s.length - s.diameter) / (s.length + s.diameter)
    # (L - D)/(L + D) -> delta_rho omega**2 a**3 / (16 Gamma) = bond / 16, next term -bond**2/256
    ratio = deformation / (s.bond / 16.0)
    assert ratio - 1.0 == pytest.approx(-s.bond / 16.0, rel=0.05)


def test_first_integral_and_closed_forms():
    s = drop_profile(0.1)
    # sin(phi) = R - alpha R**3 at the equator, alpha = (rho - 1) / rho**3, f = 1 / (2 (rho - 1))
    rho = s.equatorial_radius
    assert 0.1 * rho**3 - rho + 1 == pytest.approx(0.0, abs=1e-12)
    assert s.vonnegut_factor == pytest.approx(1 / (2 * (rho - 1)), rel=1e-11)


# --- independent integrations ------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.01, 0.1, 0.14, 0.148])
def test_ode_against_independent_integrations(alpha):
    ode = drop_profile(alpha, method="ode")
    fi = drop_profile(alpha, method="first-integral")
    by_quad = _by_quad_in_r(alpha)
    for half, volume, rho in ((fi.length / 2, fi.volume, fi.equatorial_radius), by_quad):
        assert ode.length / 2 == pytest.approx(half, rel=1e-10)
        assert ode.volume == pytest.approx(volume, rel=1e-10)
        assert ode.equatorial_radius == pytest.approx(rho, rel=1e-12)
    assert ode.arc_length == pytest.approx(fi.arc_length, rel=1e-10)
    # same parametrisation (equal arc length): the contours coincide row by row
    assert np.max(np.abs(ode.contour_rz - fi.contour_rz)) < 1e-9
    assert np.all(np.diff(ode.contour_rz[:, 0]) > 0) and np.all(np.diff(ode.contour_rz[:, 1]) < 0)


def test_ode_starts_at_the_pole_with_unit_curvature():
    s = drop_profile(0.12, n_points=2001)
    r, z = s.contour_rz[:3].T
    ds = s.arc_length / 2000
    # near the pole R = s - s**3/6 and X = s**2/2 (dphi/ds = 1 at s = 0, in units of b)
    assert r[1] == pytest.approx(ds - ds**3 / 6, rel=1e-9)
    assert s.length / 2 - z[1] == pytest.approx(ds**2 / 2, rel=1e-5)


# --- the inverse ---------------------------------------------------------------------------------


@pytest.mark.parametrize("x", [1.001, 1.2, 1.5, 2.0, 4.0, 6.0, 10.0, 20.0, 50.0])
def test_inverse_round_trip(x):
    s = drop_for_aspect_ratio(x, n_points=3)
    assert s.aspect_ratio == pytest.approx(x, rel=1e-9)
    if x <= 4.0:
        again = drop_profile(float(alpha_for_aspect_ratio(x)), n_points=3)
        assert again.aspect_ratio == pytest.approx(x, rel=1e-9)


def test_inverse_monotone_and_alpha_round_trip():
    xs = np.array([1.0001, 1.01, 1.1, 1.5, 2.0, 3.0, 5.0, 8.0])
    alphas = alpha_for_aspect_ratio(xs)
    assert alphas.shape == xs.shape and np.all(np.diff(alphas) > 0) and alphas[-1] < ALPHA_MAX
    for a in (1e-4, 0.05, 0.13, 0.148):
        x = drop_profile(a, n_points=2).aspect_ratio
        assert float(alpha_for_aspect_ratio(x)) == pytest.approx(a, rel=1e-8)


# --- lookup tables -------------------------------------------------------------------------------


def test_tables_against_direct_solves_off_grid():
    rng = np.random.default_rng(14)
    xs = np.concatenate([1 + 10 ** rng.uniform(-6, 0, 8), rng.uniform(2, 60, 8)])
    f, v = vonnegut_factor(xs), volume_over_r3(xs)
    for x, fi, vi in zip(xs, f, v, strict=True):
        s = drop_for_aspect_ratio(x, n_points=2, method="first-integral")
        assert fi == pytest.approx(s.vonnegut_factor, rel=1e-8)
        assert vi == pytest.approx(s.volume_over_r3, rel=1e-8)


def test_tables_ends_and_errors():
    assert volume_over_r3(1.0 + 1e-8) == pytest.approx(SPHERE_VOLUME, rel=1e-7)
    assert volume_over_r3(1000.0) == pytest.approx(2000 * math.pi - 4 * math.pi / 3, rel=1e-12)
    assert vonnegut_factor(1000.0) == 1.0
    with pytest.raises(ValueError, match="longer than wide"):
        vonnegut_factor([2.0, 0.9])
    assert np.isnan(volume_over_r3([2.0, 0.9], out_of_range="nan")[1])


def test_bond_lookup_and_derivative():
    model = DropModel(Gamma_N_m=2e-3, delta_rho_kg_m3=150.0, radius_m=0.8e-3)
    for omega in (50.0, 400.0, 1500.0):
        exact = model.shape(omega, n_points=2)
        assert float(model.aspect_ratio(omega)) == pytest.approx(exact.aspect_ratio, rel=1e-8)
    bond = np.array([1e-3, 0.3, 3.0, 30.0])
    x, dx = aspect_ratio_for_bond(bond, derivative=True)
    assert np.all(np.diff(x) > 0)
    h = 1e-5
    fd = aspect_ratio_for_bond(bond * math.exp(h)) - aspect_ratio_for_bond(bond * math.exp(-h))
    assert dx == pytest.approx(fd / (2 * h), rel=1e-6)
    assert aspect_ratio_for_bond(0.0) == 1.0
    with pytest.raises(ValueError, match="Bond number"):
        aspect_ratio_for_bond(1e5)


# --- SI: Gamma from a shape, the forward model ---------------------------------------------------


def test_gamma_from_shape_round_trip_and_vonnegut_bias():
    gamma, drho, a = 5e-3, 200.0, 0.5e-3
    model = DropModel.from_volume(
        Gamma_N_m=gamma, delta_rho_kg_m3=drho, volume_m3=4 * math.pi * a**3 / 3
    )
    assert model.radius_m == pytest.approx(a, rel=1e-14)
    omega = np.array([100.0, 300.0, 1000.0, 3000.0])
    pred = model.predict(omega)
    assert np.all(np.diff(pred.aspect_ratio) > 0)
    got = gamma_from_shape(
        length_m=pred.length_m, diameter_m=pred.diameter_m, omega_rad_s=omega, delta_rho_kg_m3=drho
    )
    assert got == pytest.approx(np.full(4, gamma), rel=1e-8)
    raw = vonnegut_gamma(diameter_m=pred.diameter_m, omega_rad_s=omega, delta_rho_kg_m3=drho)
    assert np.all(raw < gamma) and raw / gamma == pytest.approx(1 / pred.vonnegut_factor)
    with pytest.raises(ValueError, match="lighter"):
        gamma_from_shape(length_m=2e-3, diameter_m=1e-3, omega_rad_s=100.0, delta_rho_kg_m3=-5)


def test_drop_model_shape_contour_and_rest():
    model = DropModel(Gamma_N_m=1e-3, delta_rho_kg_m3=500.0, radius_m=1e-3)
    pred = model.predict([0.0, 250.0])
    assert pred.aspect_ratio[0] == 1.0
    assert pred.diameter_m[0] == pytest.approx(2e-3, rel=1e-6)
    contour = model.contour_rz_m(250.0)
    assert contour[0] == pytest.approx([0.0, pred.length_m[1] / 2], rel=1e-8)
    assert contour[-1] == pytest.approx([pred.diameter_m[1] / 2, 0.0], rel=1e-8)
    # the volume is conserved: the solid of revolution of the contour holds 4 pi a**3 / 3
    r, z = contour[::-1].T
    volume = 2 * math.pi * np.trapezoid(r**2, z)
    assert volume == pytest.approx(model.volume_m3, rel=1e-3)
    with pytest.raises(ValueError, match="lighter"):
        DropModel(Gamma_N_m=1e-3, delta_rho_kg_m3=-10.0, radius_m=1e-3)


def test_bad_parameters():
    with pytest.raises(ValueError, match="closed drop"):
        drop_profile(ALPHA_MAX)
    with pytest.raises(ValueError, match="exactly one"):
        drop_profile(0.1, alpha_gap=0.01)
    with pytest.raises(ValueError, match="method"):
        drop_profile(0.1, method="euler")
    with pytest.raises(ValueError, match="n_points"):
        drop_profile(0.1, n_points=1)
    with pytest.raises(ValueError, match="longer than wide"):
        drop_for_aspect_ratio(1.0)


def test_public_names():
    assert solver.drop_profile is drop_profile and solver.DropModel is DropModel
    assert solver.DropShape is type(drop_profile(0.05, n_points=2))


# --- sdt-model drop ------------------------------------------------------------------------------


def test_cli_drop_json(capsys):
    assert main(["drop", "--aspect-ratio", "1.5,2,4", "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["aspect_ratio"] for r in rows] == [1.5, 2.0, 4.0]
    for r in rows:
        assert {"aspect_ratio", "alpha", "vonnegut_factor", "volume_over_r3"} <= set(r)
        s = drop_for_aspect_ratio(r["aspect_ratio"], n_points=2, method="ode")
        assert r["alpha"] == pytest.approx(s.alpha, rel=1e-9)
        assert r["vonnegut_factor"] == pytest.approx(s.vonnegut_factor, rel=1e-8)
        assert r["volume_over_r3"] == pytest.approx(s.volume_over_r3, rel=1e-8)
        assert r["vonnegut_factor"] == pytest.approx(vonnegut_factor(r["aspect_ratio"]), rel=1e-8)


def test_cli_drop_text_and_errors(capsys):
    assert main(["drop", "--aspect-ratio", "1.5,20", "--format", "text"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3 and "alpha" in lines[0]
    assert main(["drop", "--aspect-ratio", "0.8"]) == 2
    assert "aspect ratio" in capsys.readouterr().err
