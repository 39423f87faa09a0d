"""The blurred projected-thickness edge model, the sub-pixel edges, the walls and the shape,
checked against renders with known truth (:func:`sdt_pipeline.synth.render_frame`)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from sdt_pipeline.image import (
    axis_vectors,
    bead_shape,
    blurred_edge,
    find_walls,
    fit_edges,
    saturation_level,
    segment_bead,
)
from sdt_pipeline.synth import RenderSettings, render_frame, spheroid_contour_rz

R0_UM = 730.0
SETTINGS = RenderSettings()  # the paper's camera: 2.3 µm/px, n = 1.299, 2600 x 1950
N = SETTINGS.refractive_index
PX = SETTINGS.pixel_size_um


def spheroid(d):
    b = R0_UM / d ** (1 / 3)
    return spheroid_contour_rz(b, d * b), 2 * d * b, 2 * b


@pytest.fixture(scope="module")
def frame_d2():
    contour, length, width = spheroid(2.0)
    img = render_frame(contour, settings=SETTINGS, rng=np.random.default_rng(11), offset_um=5.0)
    return img, length, width


def analyse(img, *, angle=0.0, refine=True):
    seg = segment_bead(img)
    edges = fit_edges(img, seg, saturation=saturation_level(img.max()))
    return (
        seg,
        edges,
        bead_shape(edges, refractive_index=N, axis_angle_rad=angle, refine_tilt=refine),
    )


@pytest.mark.parametrize("pixel", [0.0, 1.0])
@pytest.mark.parametrize("x", [-3.0, -0.5, 0.0, 0.7, 2.0, 6.0, 11.5, 12.5, 23.0])
def test_blurred_edge_matches_direct_integration(x, pixel):
    sigma, rho = 1.7, 80.0
    u = x * sigma

    def blurred(uu):
        def integrand(v):
            thickness = np.sqrt(max(v * (2 * rho - v), 0.0)) / np.sqrt(2 * rho)
            return thickness * np.exp(-0.5 * ((uu - v) / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma)

        lo, hi = max(0.0, uu - 10 * sigma), uu + 10 * sigma
        return integrate.quad(integrand, lo, hi, points=[0.0] if lo == 0 else None, limit=200)[0]

    if pixel:
        exact = integrate.quad(blurred, u - pixel / 2, u + pixel / 2)[0] / pixel
    else:
        exact = blurred(u)
    model = float(blurred_edge(np.array(u), sigma, rho, pixel=pixel))
    # the model is second order in u/ρ: within 2e-3 up to u = ρ/2, the longest profile used
    assert model == pytest.approx(exact, rel=2e-3 if u > rho / 4 else 2e-4, abs=1e-6)


@pytest.mark.parametrize("pixel", [0.0, 1.0])
def test_blurred_edge_derivatives(pixel):
    # (below the switch from the quadrature to the asymptotic series at u/σ = 12, where the
    # values join to 1e-6 relative: too little for the fit, enough to spoil a finite difference)
    u = np.linspace(-4, 14, 50)
    sigma, rho, eps = 1.3, 60.0, 1e-2  # a step spanning table nodes: their kinks average out
    _, du, ds = blurred_edge(u, sigma, rho, pixel=pixel, derivatives=True)

    def h(uu, ss):
        return blurred_edge(uu, ss, rho, pixel=pixel)

    num_du = (h(u + eps, sigma) - h(u - eps, sigma)) / (2 * eps)
    num_ds = (h(u, sigma + eps) - h(u, sigma - eps)) / (2 * eps)
    np.testing.assert_allclose(du, num_du, rtol=2e-3, atol=1e-5)
    np.testing.assert_allclose(ds, num_ds, rtol=2e-3, atol=1e-5)


def test_fitted_edge_is_unbiased_where_the_half_maximum_is_not(frame_d2):
    img, length, width = frame_d2
    seg, edges, shape = analyse(img)
    assert shape.width_true_px * PX == pytest.approx(width, rel=1e-3)
    assert shape.length_px * PX == pytest.approx(length, rel=1e-3)
    # the naive alternative: half-maximum crossings on the central column, background removed
    col = img[:, round(shape.centroid_rc[1])].astype(float)
    half = seg.background + 0.5 * (col.max() - seg.background)
    above = np.nonzero(col > half)[0]
    half_width_um = (above[-1] - above[0] + 1) * PX / N
    assert half_width_um < 0.9 * width  # the iso-line sits well inside the true edge
    assert 0.5 < np.median(edges.sigma_px) < 2.5  # PSF 2.5 µm / 2.3 µm plus the pixel


def test_walls_give_the_axis(frame_d2):
    img, *_ = frame_d2
    seg = segment_bead(img)
    walls = find_walls(img, seg)
    assert walls is not None
    centre_row = (SETTINGS.frame_shape[0] - 1) / 2
    assert walls.point_rc[0] == pytest.approx(centre_row, abs=0.3)
    assert walls.angle_rad == pytest.approx(0.0, abs=2e-4)
    expected_sep = 2 * N * 0.5 * SETTINGS.capillary_diameter_um / PX
    assert walls.separation_px == pytest.approx(expected_sep, abs=2.0)
    assert find_walls(img, seg, vertical=True) is None  # no walls across a horizontal capillary
    # with the capillary's diameter known, lines at another separation are not its walls
    assert find_walls(img, seg, expected_separation_px=expected_sep) is not None
    assert find_walls(img, seg, expected_separation_px=1.2 * expected_sep) is None


@pytest.mark.parametrize("walls_visible", [True, False])
def test_tilt_of_three_degrees(frame_d2, walls_visible):
    img0, *_ = frame_d2
    settings = RenderSettings(wall_fraction=0.04 if walls_visible else 0.0)
    contour, *_ = spheroid(2.0)
    img = render_frame(
        contour, settings=settings, rng=np.random.default_rng(12), tilt_deg=3.0, offset_um=5.0
    )
    seg = segment_bead(img)
    walls = find_walls(img, seg)
    assert (walls is not None) == walls_visible
    angle = walls.angle_rad if walls is not None else 0.0
    edges = fit_edges(img, seg, saturation=255)
    shape = bead_shape(edges, refractive_index=N, axis_angle_rad=angle, refine_tilt=not walls)
    # synth tilts counter-clockwise on screen: the axis angle toward increasing row is -3°
    assert np.degrees(shape.axis_angle_rad) == pytest.approx(-3.0, abs=0.1)
    *_, shape0 = analyse(img0)
    d0 = shape0.length_px / shape0.width_true_px
    d3 = shape.length_px / shape.width_true_px
    assert d3 == pytest.approx(d0, rel=1e-3)
    if walls is not None:
        _, e_y = axis_vectors(shape.axis_angle_rad)
        offset_app_px = (np.array(shape.centroid_rc) - walls.point_rc) @ e_y
        assert offset_app_px == pytest.approx(5.0 * N / PX, abs=1.0)


def test_vertical_axis():
    contour, length, width = spheroid(3.0)
    settings = RenderSettings(axis="vertical", frame_shape=(2600, 1950))
    img = render_frame(contour, settings=settings, rng=np.random.default_rng(13))
    seg = segment_bead(img)
    walls = find_walls(img, seg, vertical=True)
    assert walls is not None and np.degrees(walls.angle_rad) == pytest.approx(90, abs=0.05)
    edges = fit_edges(img, seg, saturation=255)
    shape = bead_shape(edges, refractive_index=N, axis_angle_rad=walls.angle_rad, refine_tilt=False)
    assert shape.length_px * PX == pytest.approx(length, rel=1e-3)
    assert shape.width_true_px * PX == pytest.approx(width, rel=1e-3)
