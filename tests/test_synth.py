"""The synthetic renderer: geometry against the analytic projection, photometry, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdt_pipeline.errors import SDTError
from sdt_pipeline.synth import (
    RenderSettings,
    SynthInputError,
    contour_volume_um3,
    render_frame,
    spheroid_contour_rz,
)

N_FLUID = 1.299
PX_UM = 10.0
A_UM, C_UM = 300.0, 900.0  # equatorial radius, polar half-length of the test spheroid
SMALL = RenderSettings(
    pixel_size_um=PX_UM,
    frame_shape=(200, 300),
    refractive_index=N_FLUID,
    capillary_diameter_um=1200,
)


def _spheroid_volume(a, c):
    return 4.0 / 3.0 * math.pi * a * a * c


def _brute_pixel_average(rows, col, centre_rc, a, c, *, n, px, k=300):
    """Pixel average of 2 sqrt(r(z)² − (y_app/n)²) over pixels (rows, col) by k×k midpoints
    (horizontal axis, no tilt: z along +col, y_app up = −row)."""
    sub = (np.arange(k) + 0.5) / k - 0.5
    z = (col + sub - centre_rc[1]) * px
    r2 = np.clip(a * a * (1.0 - (z / c) ** 2), 0.0, None)
    out = []
    for row in rows:
        y_app = -(row + sub - centre_rc[0]) * px
        t = 2.0 * np.sqrt(np.clip(r2[None, :] - (y_app[:, None] / n) ** 2, 0.0, None))
        out.append(t.mean())
    return np.array(out)


def test_spheroid_contour_and_volume():
    con = spheroid_contour_rz(A_UM, C_UM, n_points=501)
    assert con.shape == (501, 2)
    assert tuple(con[0]) == (0.0, C_UM) and tuple(con[-1]) == (A_UM, 0.0)
    assert contour_volume_um3(con) == pytest.approx(_spheroid_volume(A_UM, C_UM), rel=1e-6)
    # given from the equator to the pole it is the same body
    assert contour_volume_um3(con[::-1]) == pytest.approx(contour_volume_um3(con), rel=1e-12)


def test_exact_profile_across_the_bead_is_the_magnified_projected_thickness():
    con = spheroid_contour_rz(A_UM, C_UM)
    centre = (99.37, 150.21)
    img = render_frame(con, settings=SMALL, exact=True, centre_px_rc=centre)
    assert img.dtype == np.float64 and img.shape == SMALL.frame_shape
    col = 150
    rows = np.arange(40, 160)
    ref = _brute_pixel_average(rows, col, centre, A_UM, C_UM, n=N_FLUID, px=PX_UM)
    got = img[rows, col]
    # the midpoint reference itself is good to ~1e-3 µm at the square-root edge
    np.testing.assert_allclose(got, ref, atol=5e-3 * 2 * A_UM / 100, rtol=2e-5)
    # the apparent half-width is n·a, not a: the bead's rows end where n·a ends
    lit = np.flatnonzero(img[:, col] > 0)
    half_width_px = N_FLUID * A_UM / PX_UM
    assert lit[0] == math.floor(centre[0] - half_width_px + 0.5)
    assert lit[-1] == math.ceil(centre[0] + half_width_px - 0.5)
    # and along the axis (no magnification) the bead ends at ±c
    lit = np.flatnonzero(img[round(centre[0]), :] > 0)
    assert lit[0] == math.floor(centre[1] - C_UM / PX_UM + 0.5)
    assert lit[-1] == math.ceil(centre[1] + C_UM / PX_UM - 0.5)


def test_exact_profile_along_the_axis_near_the_pole():
    con = spheroid_contour_rz(A_UM, C_UM)
    centre = (99.5, 150.0)  # the axis runs along the boundary between rows 99 and 100
    img = render_frame(con, settings=SMALL, exact=True, centre_px_rc=centre)
    cols = np.arange(225, 242)  # the last ~15 pixels before the pole at col 240
    ref = np.array(
        [_brute_pixel_average([99], c, centre, A_UM, C_UM, n=N_FLUID, px=PX_UM)[0] for c in cols]
    )
    np.testing.assert_allclose(img[99, cols], ref, atol=0.05, rtol=2e-4)


@pytest.mark.parametrize(
    ("axis", "tilt_deg", "offset_um"),
    [("horizontal", 0.0, 0.0), ("horizontal", 3.7, 12.0), ("vertical", -20.0, -7.0)],
)
def test_total_intensity_is_n_times_the_volume(axis, tilt_deg, offset_um):
    settings = RenderSettings(
        pixel_size_um=PX_UM, frame_shape=(240, 240), refractive_index=N_FLUID, axis=axis
    )
    for a, c in [(300.0, 900.0), (250.0, 600.0)]:
        con = spheroid_contour_rz(a, c)
        img = render_frame(
            con, settings=settings, exact=True, tilt_deg=tilt_deg, offset_um=offset_um
        )
        volume = img.sum() * PX_UM**2 / N_FLUID
        assert volume == pytest.approx(_spheroid_volume(a, c), rel=1e-6)


def _moments(img):
    rr, cc = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    m = img.sum()
    r0, c0 = (img * rr).sum() / m, (img * cc).sum() / m
    mrr = (img * (rr - r0) ** 2).sum() / m
    mcc = (img * (cc - c0) ** 2).sum() / m
    mrc = (img * (rr - r0) * (cc - c0)).sum() / m
    return r0, c0, mrr, mcc, mrc


def test_orientation_offset_and_tilt_conventions():
    con = spheroid_contour_rz(A_UM, C_UM)
    centre = (100.2, 149.7)
    shift_px = N_FLUID * 20.0 / PX_UM  # the image shows n × the true offset
    img = render_frame(con, settings=SMALL, exact=True, centre_px_rc=centre, offset_um=20.0)
    r0, c0, mrr, mcc, _ = _moments(img)
    assert r0 == pytest.approx(centre[0] - shift_px, abs=1e-4)  # +y is up the image
    assert c0 == pytest.approx(centre[1], abs=1e-4)
    assert mcc > mrr  # horizontal: long along the columns

    vertical = RenderSettings(
        pixel_size_um=PX_UM, frame_shape=(300, 200), refractive_index=N_FLUID, axis="vertical"
    )
    img = render_frame(con, settings=vertical, exact=True, centre_px_rc=centre[::-1], offset_um=20)
    r0, c0, mrr, mcc, _ = _moments(img)
    assert c0 == pytest.approx(centre[0] + shift_px, abs=1e-4)  # +y along increasing column
    assert r0 == pytest.approx(centre[1], abs=1e-4)
    assert mrr > mcc

    square = RenderSettings(pixel_size_um=PX_UM, frame_shape=(260, 260), refractive_index=N_FLUID)
    img = render_frame(con, settings=square, exact=True, tilt_deg=25.0)
    _, _, mrr, mcc, mrc = _moments(img)
    # principal axis, counter-clockwise on screen (rows grow downwards)
    angle = 0.5 * math.degrees(math.atan2(-2.0 * mrc, mcc - mrr))
    assert angle == pytest.approx(25.0, abs=0.05)


def test_same_seed_same_frame_and_different_seed_different_frame():
    con = spheroid_contour_rz(A_UM, C_UM)
    f1 = render_frame(con, settings=SMALL, rng=np.random.default_rng(7))
    f2 = render_frame(con, settings=SMALL, rng=np.random.default_rng(7))
    f3 = render_frame(con, settings=SMALL, rng=np.random.default_rng(8))
    assert f1.dtype == np.uint8
    np.testing.assert_array_equal(f1, f2)
    assert np.any(f1 != f3)


def test_noise_is_poisson_plus_read_noise():
    flat = RenderSettings(
        pixel_size_um=PX_UM,
        frame_shape=(200, 300),
        bit_depth=16,
        full_well_e=60000.0,
        read_noise_e=20.0,
        background_fraction=0.1,
        glow_fraction=0.0,
        wall_fraction=0.0,
        n_dust=0,
    )
    con = spheroid_contour_rz(A_UM, C_UM)
    rng = np.random.default_rng(3)
    expected = render_frame(con, settings=flat, noise=False)
    frame = render_frame(con, settings=flat, rng=rng)
    assert frame.dtype == np.uint16
    patch = (slice(0, 30), slice(0, 300))  # background, far from the bead
    diff = frame[patch].astype(float) - expected[patch]
    gain = flat.full_well_e / flat.max_value
    mean_adu = expected[patch].mean()
    var_expected = mean_adu / gain + (flat.read_noise_e / gain) ** 2 + 1.0 / 12.0
    assert abs(diff.mean()) < 4.0 * math.sqrt(var_expected / diff.size)
    assert diff.var() == pytest.approx(var_expected, rel=0.08)


def test_saturation_clips_at_full_scale_only_when_asked():
    con = spheroid_contour_rz(A_UM, C_UM)
    normal = render_frame(con, settings=SMALL, noise=False, dust_px_rc=np.zeros((0, 4)))
    assert normal.max() < SMALL.max_value
    bright = RenderSettings(**{**SMALL.to_dict(), "bead_peak_fraction": 1.6})
    sat = render_frame(con, settings=bright, rng=np.random.default_rng(0))
    assert sat.max() == 255
    assert np.count_nonzero(sat == 255) > 100


def test_psf_blur_conserves_the_bead_signal():
    base = {**SMALL.to_dict(), "n_dust": 0}
    con = spheroid_contour_rz(A_UM, C_UM)
    sharp = render_frame(con, settings=RenderSettings(**{**base, "psf_sigma_um": 0.0}), noise=False)
    blur = render_frame(con, settings=RenderSettings(**{**base, "psf_sigma_um": 25.0}), noise=False)
    assert blur.sum() == pytest.approx(sharp.sum(), rel=1e-9)
    assert blur.max() < sharp.max()


def test_walls_and_dust_are_in_the_background():
    base = {**SMALL.to_dict(), "psf_sigma_um": 0.0, "glow_fraction": 0.0}
    con = spheroid_contour_rz(100.0, 300.0)
    plain = RenderSettings(**{**base, "wall_fraction": 0.0, "n_dust": 0})
    walls = RenderSettings(**{**base, "n_dust": 0})
    f0 = render_frame(con, settings=plain, noise=False)
    fw = render_frame(con, settings=walls, noise=False)
    profile = (fw - f0)[:, 10]
    wall_px = N_FLUID * 600.0 / PX_UM  # apparent: n × the inner radius
    peaks = sorted(np.argsort(profile)[-2:])
    assert peaks == [round(99.5 - wall_px), round(99.5 + wall_px)]

    dusty = RenderSettings(**{**base, "wall_fraction": 0.0, "n_dust": 40})
    fd = render_frame(con, settings=dusty, noise=False, rng=np.random.default_rng(5))
    exact = render_frame(con, settings=dusty, exact=True)
    assert np.any(np.abs(fd - f0) > 0.02 * 255)  # specks are there ...
    assert np.abs(fd - f0)[exact > 0].max() < 1e-3 * 255  # ... but not on the bead

    speck = np.array([[20.0, 30.0, 1.5, 0.2]])
    fs = render_frame(con, settings=dusty, noise=False, dust_px_rc=speck)
    assert (fs - f0)[20, 30] == pytest.approx(0.2 * 255, rel=1e-9)


def test_invalid_inputs_raise_specific_errors():
    con = spheroid_contour_rz(A_UM, C_UM)
    with pytest.raises(SynthInputError, match="contour_rz_um"):
        render_frame(np.ones((5, 3)), settings=SMALL, exact=True)
    with pytest.raises(SynthInputError, match="monoton"):
        render_frame(np.array([[0, 1], [1, 0.5], [2, 0.7], [3, 0]]), settings=SMALL, exact=True)
    with pytest.raises(SynthInputError, match="off the axis"):
        render_frame(con[200:], settings=SMALL, exact=True)
    with pytest.raises(SynthInputError, match="rng"):
        render_frame(con, settings=SMALL)
    with pytest.raises(SDTError, match="bit_depth"):
        RenderSettings(bit_depth=12)
