"""Per-frame drop measurement: the Young–Laplace fit, round trips on rendered drops in both
imaging modes, the cylinder-limit fallback, the imaging check, clipped and wall-touching drops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from sdt_pipeline import flags
from sdt_pipeline.config import Optics
from sdt_pipeline.drop import young_laplace
from sdt_pipeline.drop.frame import (
    DROP_FLAG_COLUMNS,
    DROP_FRAME_COLUMNS,
    VONNEGUT_ASPECT_RATIO,
    drop_contour_px_rc,
    drop_frame_edges,
    measure_drop_frame,
)
from sdt_pipeline.drop.young_laplace import (
    fit_young_laplace,
    lam_for_aspect_ratio,
    meridian,
    model_contour_px_rc,
)
from sdt_pipeline.image import axis_vectors
from sdt_pipeline.image.brightfield import blurred_step
from sdt_pipeline.image.polarity import detect_polarity
from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.synth import (
    BrightfieldLook,
    RenderSettings,
    drop_contour_rz_um,
    render_drop_frame,
)
from solver.drop import drop_for_aspect_ratio

N = 1.299
DELTA_RHO = 200.0
OMEGA = float(omega_from_rpm(6000.0))
# a drop of L/D ~ 1.93, ~170 x 115 px (apparent) in a small frame, its capillary walls in view
GAMMA_N_M, RADIUS_UM = 2.5e-5, 130.0
# a long drop (a = 100 um: L/D ~ 8, ~310 x 50 px)
LONG_GAMMA_N_M = 1.8e-6
SETTINGS = RenderSettings(
    frame_shape=(400, 640), capillary_diameter_um=600.0, n_dust=0, glow_fraction=0.02
)
OPTICS = Optics(pixel_size_um=SETTINGS.pixel_size_um, refractive_index=N, axis="horizontal")


def _points(aspect_ratio, b_px, *, noise=0.0, theta=0.02, centre=(500.3, 700.7), seed=0):
    """Points of the exact contour (apparent), rotated by ``theta``, with Gaussian noise (px)."""
    shape = drop_for_aspect_ratio(aspect_ratio, n_points=2001)
    c = shape.contour_rz[np.linspace(0, 2000, 40).astype(int)] * b_px
    z = np.concatenate([c[:, 1], -c[:, 1], c[:, 1], -c[:, 1]])
    y = N * np.concatenate([c[:, 0], c[:, 0], -c[:, 0], -c[:, 0]])
    e_z, e_y = axis_vectors(theta)
    pts = np.asarray(centre) + z[:, None] * e_z + y[:, None] * e_y
    return shape, pts + np.random.default_rng(seed).normal(0.0, noise, pts.shape)


def _fit(pts, aspect_ratio_start, b_start):
    return fit_young_laplace(
        pts,
        refractive_index=N,
        centre_rc=(502.0, 698.0),
        axis_angle_rad=0.0,
        apex_radius_px=b_start,
        lam=lam_for_aspect_ratio(aspect_ratio_start),
    )


# --- the Young–Laplace model and fit ----------------------------------------------------------


@pytest.mark.parametrize("aspect_ratio", [1.1, 2.0, 4.0, 12.0])
def test_meridian_matches_the_solver_profile(aspect_ratio):
    shape = drop_for_aspect_ratio(aspect_ratio)
    m = meridian(math.log((shape.equatorial_radius - 1.0) / (1.5 - shape.equatorial_radius)))
    assert m.aspect_ratio == pytest.approx(shape.aspect_ratio, rel=1e-7)
    assert m.r[0] == pytest.approx(shape.equatorial_radius) and m.r[-1] == 0.0
    # every meridian node lies on the solver's (dense) contour
    dense = drop_for_aspect_ratio(aspect_ratio, n_points=20001).contour_rz
    r_at = np.interp(m.x, dense[::-1, 1], dense[::-1, 0])
    assert np.max(np.abs(r_at - m.r)[m.x < 0.98 * m.half_length]) < 1e-6


@pytest.mark.parametrize("aspect_ratio", [1.1, 1.5, 2.0, 4.0, 8.0])
def test_fit_recovers_an_exact_contour(aspect_ratio):
    shape, pts = _points(aspect_ratio, 120.0)
    fit = _fit(pts, aspect_ratio * 1.02, 120.0 * 1.02)
    assert fit.converged
    assert fit.apex_radius_px == pytest.approx(120.0, rel=1e-7)
    assert fit.aspect_ratio == pytest.approx(aspect_ratio, rel=1e-7)
    assert fit.centre_rc == pytest.approx((500.3, 700.7), abs=1e-5)
    assert fit.axis_angle_rad == pytest.approx(0.02, abs=1e-7)
    gamma, _ = fit.gamma_N_m(omega_rad_s=1.0, delta_rho_kg_m3=1.0, pixel_size_um=1.0)
    assert gamma == pytest.approx((120e-6) ** 3 / (8 * shape.alpha), rel=1e-6)


@pytest.mark.parametrize("aspect_ratio", [1.2, 1.5, 2.4])
def test_fit_stops_at_the_least_squares_minimum(aspect_ratio):
    """On scattered points Γ is that of the cost's minimum (an independent minimiser's, started
    from the fit) to 3e-7: the chord's normal in the Jacobian used to stall the fit up to ~3e-6
    short of it (the most near a sphere, where b and λ trade off)."""

    def log_gamma(v):
        return 3.0 * v[3] - math.log(meridian(v[4]).alpha)

    def distances(v, pts):
        return young_laplace._residuals(v, pts, N)[0]

    for seed in (0, 2, 3, 4):  # seed 1 draws an outlier: the fit's points would not be these
        _, pts = _points(aspect_ratio, 120.0, noise=0.2, seed=seed)
        fit = _fit(pts, aspect_ratio * 1.03, 124.0)
        assert fit.converged and fit.n_rejected == 0
        q = np.array([*fit.centre_rc, fit.axis_angle_rad, math.log(fit.apex_radius_px), fit.lam])
        scale = [1.0, 1.0, 1e-3, 1e-3, 1e-2]
        tight = {"xtol": 1e-15, "ftol": 1e-15, "gtol": 1e-15, "diff_step": 1e-7}
        best = least_squares(distances, q, args=(pts,), x_scale=scale, **tight).x
        assert log_gamma(q) == pytest.approx(log_gamma(best), abs=3e-7)


def test_fit_error_matches_the_scatter():
    rel, errs = [], []
    for seed in range(12):
        shape, pts = _points(2.0, 120.0, noise=0.05, seed=seed)
        fit = _fit(pts, 2.04, 123.0)
        gamma, err = fit.gamma_N_m(omega_rad_s=1.0, delta_rho_kg_m3=1.0, pixel_size_um=1.0)
        rel.append(gamma / ((120e-6) ** 3 / (8 * shape.alpha)) - 1)
        errs.append(err / gamma)
    assert abs(np.mean(rel)) < 3 * np.mean(errs) / np.sqrt(len(rel))
    assert 0.6 < np.std(rel) / np.mean(errs) < 1.6


def test_fit_drops_an_outlier():
    _, pts = _points(2.0, 120.0, noise=0.03)
    pts[5] += 6.0  # a dust speck on the edge
    fit = _fit(pts, 2.0, 120.0)
    assert fit.n_rejected >= 1
    assert fit.aspect_ratio == pytest.approx(2.0, rel=1e-3)


def test_model_contour_is_closed_and_on_the_points():
    _, pts = _points(3.0, 80.0, theta=-0.1)
    fit = _fit(pts, 3.0, 80.0)
    contour = model_contour_px_rc(
        centre_rc=fit.centre_rc,
        axis_angle_rad=fit.axis_angle_rad,
        apex_radius_px=fit.apex_radius_px,
        lam=fit.lam,
        refractive_index=N,
    )
    gaps = np.linalg.norm(np.diff(contour, axis=0, append=contour[:1]), axis=1)
    assert gaps.max() < 20.0
    nearest = np.min(np.linalg.norm(pts[:, None] - contour[None], axis=2), axis=1)
    assert np.max(nearest) < 1.0


def test_blurred_step_derivatives():
    x, sigma = np.linspace(-8, 8, 41), np.full(41, 1.3)
    s, ds, dsig = blurred_step(x, sigma, derivatives=True)
    h = 1e-6
    assert np.allclose(ds, (blurred_step(x + h, sigma) - blurred_step(x - h, sigma)) / 2e-6)
    assert np.allclose(dsig, (blurred_step(x, sigma + h) - blurred_step(x, sigma - h)) / 2e-6)
    assert s[0] < 1e-6 and s[-1] > 1 - 1e-6 and s[20] == pytest.approx(0.5)


# --- rendered drops --------------------------------------------------------------------------


def _render(imaging, *, gamma=GAMMA_N_M, radius=RADIUS_UM, settings=SETTINGS, seed=0, **kw):
    contour, shape, _ = drop_contour_rz_um(
        Gamma_N_m=gamma, delta_rho_kg_m3=DELTA_RHO, radius_um=radius, omega_rad_s=OMEGA
    )
    rng = np.random.default_rng(seed)
    rows, cols = settings.frame_shape
    centre = ((rows - 1) / 2 + rng.uniform(-0.5, 0.5), (cols - 1) / 2 + rng.uniform(-0.5, 0.5))
    img = render_drop_frame(
        contour, imaging=imaging, settings=settings, rng=rng, centre_px_rc=centre, **kw
    )
    return img, shape


def _measure(img, imaging, optics=OPTICS):
    return measure_drop_frame(
        img, optics=optics, imaging=imaging, omega_rad_s=OMEGA, delta_rho_kg_m3=DELTA_RHO
    )


@pytest.fixture(scope="module", params=["fluorescence", "brightfield"])
def rendered(request):
    """Three noisy frames of the test drop in one imaging mode, and the truth."""
    frames, shape = zip(*(_render(request.param, seed=s) for s in range(3)), strict=True)
    return request.param, frames, shape[0]


def test_round_trip_gamma_and_aspect_ratio(rendered):
    imaging, frames, shape = rendered
    for img in frames:
        row = _measure(img, imaging)
        assert list(row) == DROP_FRAME_COLUMNS
        assert row["usable"] and row["method"] == "young-laplace", row["note"]
        assert row["imaging_detected"] == imaging
        assert row["flags"] == ""  # the walls are in view: no no_axis either
        assert row["Gamma_mN_m"] == pytest.approx(1e3 * GAMMA_N_M, rel=0.01)
        assert row["Gamma_stat_err_mN_m"] < 0.005 * row["Gamma_mN_m"]
        total = np.hypot(row["Gamma_stat_err_mN_m"], row["Gamma_edge_err_mN_m"])
        assert row["Gamma_edge_err_mN_m"] > 0 and row["Gamma_err_mN_m"] == pytest.approx(total)
        assert row["aspect_ratio"] == pytest.approx(shape.aspect_ratio, rel=3e-3)
        assert row["yl_aspect_ratio"] == pytest.approx(shape.aspect_ratio, rel=3e-3)
        assert row["Gamma_vonnegut_corrected_mN_m"] == pytest.approx(1e3 * GAMMA_N_M, rel=0.02)
        # raw Vonnegut is well below for a short drop (f(1.93) ~ 1.2)
        assert row["Gamma_vonnegut_mN_m"] < 0.9 * row["Gamma_vonnegut_corrected_mN_m"]
        assert row["wall_separation_px"] == pytest.approx(N * 600.0 / 2.3, abs=1.5)
        assert abs(row["offset_um"]) < 0.5


def test_edges_and_fitted_contour_for_overlays(rendered):
    imaging, frames, _ = rendered
    row = _measure(frames[0], imaging)
    edges = drop_frame_edges(frames[0], optics=OPTICS, imaging=imaging)
    assert edges.shape == (row["n_edge_points"], 2)
    contour = drop_contour_px_rc(row, optics=OPTICS)
    nearest = np.min(np.linalg.norm(edges[:, None] - contour[None], axis=2), axis=1)
    assert np.median(nearest) < 0.5
    assert drop_contour_px_rc({**row, "yl_b_um": math.nan}, optics=OPTICS).shape == (0, 2)


def test_region_of_interest_gives_frame_positions(rendered):
    imaging, frames, _ = rendered
    full = _measure(frames[0], imaging)
    roi = Optics(
        pixel_size_um=2.3, refractive_index=N, axis="horizontal", roi_px=(20, 60, 390, 620)
    )
    row = _measure(frames[0], imaging, optics=roi)
    assert row["usable"]
    assert row["centroid_row_px"] == pytest.approx(full["centroid_row_px"], abs=0.05)
    assert row["centroid_col_px"] == pytest.approx(full["centroid_col_px"], abs=0.05)
    assert row["wall_row_px"] == pytest.approx(full["wall_row_px"], abs=0.5)
    assert row["Gamma_mN_m"] == pytest.approx(full["Gamma_mN_m"], rel=2e-3)
    edges = drop_frame_edges(frames[0], optics=roi, imaging=imaging)
    contour = drop_contour_px_rc(row, optics=roi)
    nearest = np.min(np.linalg.norm(edges[:, None] - contour[None], axis=2), axis=1)
    assert np.median(nearest) < 0.5


def test_imaging_declared_wrong_is_flagged_not_measured(rendered):
    imaging, frames, _ = rendered
    other = "brightfield" if imaging == "fluorescence" else "fluorescence"
    row = _measure(frames[0], other)
    assert row["imaging_mismatch"] and not row["usable"]
    assert "imaging_mismatch" in flags.split(row["flags"])
    assert row["imaging_detected"] == imaging
    assert math.isnan(row["Gamma_mN_m"]) and math.isnan(row["d_max_um"])
    assert imaging in row["note"] and other in row["note"]
    assert drop_frame_edges(frames[0], optics=OPTICS, imaging=other).shape == (0, 2)


@pytest.mark.parametrize("rim_fraction", [0.05, 0.3])
def test_a_bright_core_does_not_fool_the_polarity(rim_fraction):
    # a refracting drop can focus the light: its core brighter than the background
    look = BrightfieldLook(core_transmission=1.8, rim_fraction=rim_fraction)
    img, _ = _render("brightfield", look=look, seed=4)
    assert detect_polarity(img).kind == "dark"
    row = _measure(img, "brightfield")
    assert row["usable"] and row["Gamma_mN_m"] == pytest.approx(1e3 * GAMMA_N_M, rel=0.01)
    assert _measure(img, "fluorescence")["imaging_mismatch"]


def test_polarity_of_an_empty_frame_is_undecided():
    flat = np.random.default_rng(0).normal(100.0, 2.0, (200, 300))
    assert detect_polarity(flat).kind is None
    row = _measure(flat.astype(np.float32), "fluorescence")
    assert row["no_bead"] and not row["imaging_mismatch"] and not row["usable"]


@pytest.mark.parametrize(
    ("imaging", "axis", "tilt_deg"),
    [("brightfield", "horizontal", 4.0), ("fluorescence", "vertical", -3.0),
     ("brightfield", "vertical", 0.0)],
)  # fmt: skip
def test_tilted_or_vertical_capillary(imaging, axis, tilt_deg):
    shape_rc = (400, 640) if axis == "horizontal" else (640, 400)
    settings = RenderSettings(
        frame_shape=shape_rc, capillary_diameter_um=600.0, n_dust=0, axis=axis
    )
    img, shape = _render(imaging, settings=settings, tilt_deg=tilt_deg)
    row = _measure(img, imaging, optics=Optics(pixel_size_um=2.3, refractive_index=N, axis="auto"))
    assert row["usable"] and row["flags"] == "", row["note"]
    nominal = 0.0 if axis == "horizontal" else 90.0
    # tilt is counter-clockwise on screen: toward decreasing row
    assert row["axis_angle_deg"] == pytest.approx(nominal - tilt_deg, abs=0.1)
    assert row["wall_angle_deg"] == pytest.approx(nominal - tilt_deg, abs=0.1)
    assert row["Gamma_mN_m"] == pytest.approx(1e3 * GAMMA_N_M, rel=0.01)
    assert row["aspect_ratio"] == pytest.approx(shape.aspect_ratio, rel=3e-3)


@pytest.mark.parametrize("imaging", ["fluorescence", "brightfield"])
def test_long_drop_falls_back_to_corrected_vonnegut(imaging):
    # L/D ~ 8: 4/27 - alpha ~ 1e-12, the caps carry nothing about Gamma beyond the radius
    gamma = LONG_GAMMA_N_M
    settings = RenderSettings(frame_shape=(200, 480), capillary_diameter_um=300.0, n_dust=0)
    img, shape = _render(imaging, gamma=gamma, radius=100.0, settings=settings)
    assert shape.aspect_ratio > VONNEGUT_ASPECT_RATIO + 1
    row = _measure(img, imaging)
    assert row["usable"] and row["method"] == "vonnegut-corrected"
    assert "cylinder" in row["note"]
    assert row["Gamma_mN_m"] == row["Gamma_vonnegut_corrected_mN_m"]
    assert row["Gamma_mN_m"] == pytest.approx(1e3 * gamma, rel=0.01)
    assert row["Gamma_err_mN_m"] > 0
    assert row["yl_aspect_ratio"] == pytest.approx(shape.aspect_ratio, rel=3e-3)


@pytest.mark.parametrize("imaging", ["fluorescence", "brightfield"])
def test_drop_longer_than_the_field_is_clipped_and_not_used(imaging):
    gamma = LONG_GAMMA_N_M
    settings = RenderSettings(frame_shape=(200, 260), capillary_diameter_um=300.0, n_dust=0)
    img, _ = _render(imaging, gamma=gamma, radius=100.0, settings=settings)
    row = _measure(img, imaging)
    assert row["clipped"] and not row["usable"]
    assert math.isnan(row["Gamma_mN_m"]) and math.isnan(row["Gamma_vonnegut_mN_m"])
    assert "clipped" in row["note"]


@pytest.mark.parametrize("imaging", ["fluorescence", "brightfield"])
def test_drop_touching_a_wall_is_flagged_and_not_used(imaging):
    # the drop's true diameter is ~204 um: a 206 um capillary leaves it ~1 px from the walls
    settings = RenderSettings(frame_shape=(300, 640), capillary_diameter_um=206.0, n_dust=0)
    img, _ = _render(imaging, settings=settings)
    row = _measure(img, imaging)
    assert row["touches_wall"] and not row["usable"]
    assert "touches_wall" in flags.split(row["flags"])
    assert math.isnan(row["Gamma_mN_m"])


def test_rows_without_a_drop_have_every_column():
    row = _measure(np.zeros((100, 120), np.uint8), "brightfield")
    assert list(row) == DROP_FRAME_COLUMNS
    assert row["no_bead"] and row["flags"] == "no_bead"
    assert set(DROP_FLAG_COLUMNS) == set(flags.FRAME_FLAGS) | set(flags.DROP_FRAME_FLAGS)


def test_unknown_imaging_is_an_error():
    with pytest.raises(ValueError, match="imaging"):
        _measure(np.zeros((100, 120)), "phase-contrast")
