"""The synthetic renderer: geometry against the analytic projection, photometry, determinism."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sdt_pipeline.config import load_experiment
from sdt_pipeline.errors import SDTError
from sdt_pipeline.recordings import find_recordings, read_frames
from sdt_pipeline.synth import (
    FRAME_COLUMNS,
    BeadShapes,
    RenderSettings,
    SynthInputError,
    bead_shapes,
    binned_settings,
    buoyancy_offset_um,
    contour_volume_um3,
    projected_thickness_um,
    render_frame,
    render_recording,
    spheroid_contour_rz,
    stretched_contour,
    synthesize_bead,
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


def test_projected_thickness_of_a_spheroid():
    con = spheroid_contour_rz(A_UM, C_UM)
    z = np.array([0.0, 300.0, -450.0, 899.0, 950.0])
    y = np.array([0.0, 100.0, 250.0, 5.0, 0.0])
    expected = 2.0 * np.sqrt(np.clip(A_UM**2 * (1 - (z / C_UM) ** 2) - y**2, 0.0, None))
    np.testing.assert_allclose(projected_thickness_um(con, z, y), expected, rtol=1e-6, atol=1e-6)
    assert projected_thickness_um(con, 0.0, A_UM + 1.0) == 0.0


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


def _capsule_contour(radius, half_cyl, n_cap=400, n_cyl=50):
    """Cylinder of half-length ``half_cyl`` with hemispherical caps: pole to equator."""
    t = np.linspace(0.0, 0.5 * np.pi, n_cap)
    cap = np.column_stack([radius * np.sin(t), half_cyl + radius * np.cos(t)])
    cyl = np.column_stack([np.full(n_cyl, radius), np.linspace(half_cyl, 0.0, n_cyl)])
    return np.vstack([cap, cyl[1:]])


def _capsule_area_integral(z0, z1, radius, half_cyl):
    """∫ π r(z)² dz over [z0, z1] for the capsule (closed form)."""

    def prim(z):  # antiderivative of r(z)² for z >= 0
        z = np.clip(z, 0.0, half_cyl + radius)
        u = np.clip(z - half_cyl, 0.0, None)
        return radius**2 * np.minimum(z, half_cyl) + radius**2 * u - u**3 / 3.0

    def signed(z):
        return np.sign(z) * prim(np.abs(z))

    return np.pi * (signed(z1) - signed(z0))


def test_column_sums_are_the_cross_sections_of_a_capsule():
    radius, half_cyl = 200.0, 300.0
    con = _capsule_contour(radius, half_cyl)
    centre = (99.6, 150.3)
    img = render_frame(con, settings=SMALL, exact=True, centre_px_rc=centre)
    cols = np.arange(90, 211)
    z0 = (cols - 0.5 - centre[1]) * PX_UM
    ref = _capsule_area_integral(z0, z0 + PX_UM, radius, half_cyl) / PX_UM  # mean π r² (µm²)
    # a column's sum × pixel / n is the mean cross-section π r(z)² over the column
    got = img[:, cols].sum(axis=0) * PX_UM / N_FLUID
    np.testing.assert_allclose(got, ref, rtol=2e-5, atol=3e-5 * np.pi * radius**2)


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


# ------------------------------------------------------------------------------------------
# recordings and beads
# ------------------------------------------------------------------------------------------

TINY = RenderSettings(
    pixel_size_um=10.0,
    frame_shape=(120, 400),
    capillary_diameter_um=1200.0,
    psf_sigma_um=8.0,
    n_dust=3,
)
BEAD = {"G0_Pa": 10.0, "Gamma_N_m": 0.03, "R0_um": 150.0}  # beta = 20, small enough for TINY


def test_buoyancy_offset_matches_the_physics_note():
    # rho 997 in 1900 kg/m³ at omega = 800 rad/s: delta_0 = 7.3 µm (docs: physics.md)
    rpm = 800.0 * 60.0 / (2.0 * math.pi)
    off = buoyancy_offset_um([rpm], rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0)
    assert off[0] == pytest.approx(903 * 9.80665 / (1900 * 800.0**2) * 1e6, rel=1e-12)
    assert off[0] == pytest.approx(7.28, abs=0.01)
    viscous = buoyancy_offset_um(
        [rpm], rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0, R0_um=800.0, viscosity_Pa_s=0.2
    )
    assert 0 < viscous[0] < off[0]


def test_stretched_contour_keeps_volume_and_reaches_the_aspect_ratio():
    con = spheroid_contour_rz(A_UM, C_UM)
    out = stretched_contour(con, 1.7)
    assert out[0, 1] / out[-1, 0] == pytest.approx(1.7, rel=1e-12)
    assert contour_volume_um3(out) == pytest.approx(contour_volume_um3(con), rel=1e-9)


def test_biaxial_shapes_are_scaled_by_R0():
    shapes = bead_shapes(
        [6000, 12000], **BEAD, rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0, source="biaxial"
    )
    assert shapes.source == "biaxial" and shapes.beta == pytest.approx(0.03 / (10 * 150e-6))
    omega = 2 * math.pi * 6000 / 60
    assert shapes.alpha[0] == pytest.approx(903 * (150e-6) ** 2 * omega**2 / 10.0)
    for contour in shapes.contours_rz_um:
        assert contour_volume_um3(contour) == pytest.approx(4 / 3 * math.pi * 150.0**3, rel=1e-4)
    assert 1.0 < shapes.aspect_ratio[0] < shapes.aspect_ratio[1]


def test_recording_transients_relax_to_the_steady_shape():
    con = spheroid_contour_rz(100.0, 250.0)
    frames, truth = render_recording(
        con,
        rng=np.random.default_rng(1),
        settings=TINY,
        n_frames=5,
        n_transient=2,
        start_aspect_ratio=1.2,
        offset_um=3.0,
        jitter_px=0.25,
    )
    assert frames.shape == (5, *TINY.frame_shape) and frames.dtype == np.uint8
    assert list(truth.columns) == list(FRAME_COLUMNS)
    assert truth["transient"].tolist() == [True, True, False, False, False]
    d = truth["aspect_ratio"].to_numpy()
    assert 1.2 < d[0] < d[1] < d[2] == pytest.approx(2.5)
    assert np.all(d[2:] == d[2])
    assert truth["offset_um"].iloc[0] > truth["offset_um"].iloc[1] > 3.0
    assert np.all(truth["offset_um"].iloc[2:] == 3.0)
    assert truth["centre_row_px"].std() > 0  # jitter
    with pytest.raises(SynthInputError, match="does not fit"):
        render_recording(
            spheroid_contour_rz(100.0, 2500.0),
            rng=np.random.default_rng(1),
            settings=TINY,
            n_frames=1,
            n_transient=0,
        )


def _read_bead(bead_dir):
    exp = load_experiment(bead_dir)
    recs = find_recordings(bead_dir, exp)
    return exp, {r.rpm: np.stack(list(read_frames(r.path))) for r in recs}


def test_synthesized_bead_is_readable_and_deterministic(tmp_path):
    kwargs = dict(
        rpm=[6000, 9000, 12000],
        **BEAD,
        settings=TINY,
        n_frames=3,
        n_transient=1,
        source="biaxial",
        seed=11,
        tilt_deg=0.5,
    )
    a = synthesize_bead(tmp_path / "a", fmt="png", **kwargs)
    b = synthesize_bead(tmp_path / "b", fmt="tiff", **kwargs)
    c = synthesize_bead(tmp_path / "c", fmt="png", **{**kwargs, "seed": 12})
    exp, frames_a = _read_bead(a.bead_dir)
    assert exp.optics.pixel_size_um == 10.0 and exp.optics.refractive_index == 1.299
    assert exp.sample.R0_um == 150.0 and exp.sample.rho_fluid_kg_m3 == 1900.0
    assert sorted(frames_a) == [6000.0, 9000.0, 12000.0]
    _, frames_b = _read_bead(b.bead_dir)
    _, frames_c = _read_bead(c.bead_dir)
    for rpm, stack in frames_a.items():
        assert stack.shape == (3, *TINY.frame_shape)
        np.testing.assert_array_equal(stack, frames_b[rpm])  # same seed, lossless formats
        assert np.any(stack != frames_c[rpm])
    truth = json.loads((a.bead_dir / "truth.json").read_text())
    truth_b = json.loads((b.bead_dir / "truth.json").read_text())
    for rec in truth["recordings"] + truth_b["recordings"]:
        rec.pop("path")
    assert truth == truth_b | {"format": "png"}
    assert truth["shape_source"] == "biaxial" and truth["seed"] == 11
    assert truth["G0_Pa"] == 10.0 and truth["Gamma_N_m"] == 0.03 and truth["R0_um"] == 150.0
    assert [r["rpm"] for r in truth["recordings"]] == [6000.0, 9000.0, 12000.0]
    d = [r["aspect_ratio"] for r in truth["recordings"]]
    assert d == sorted(d) and d[0] > 1
    steady = a.frames[~a.frames["transient"]]
    assert np.allclose(steady.groupby("rpm")["aspect_ratio"].first().to_numpy(), d)
    # each transient starts from the previous speed's shape
    first = a.frames[a.frames["transient"]]["aspect_ratio"].to_numpy()
    assert 1.0 < first[0] < d[0] and d[0] < first[1] < d[1]


def test_avi_is_lossless_and_odd_sizes_are_refused(tmp_path):
    kwargs = dict(
        rpm=[7000], **BEAD, settings=TINY, n_frames=2, n_transient=0, source="biaxial", seed=3
    )
    a = synthesize_bead(tmp_path / "a", fmt="avi", **kwargs)
    b = synthesize_bead(tmp_path / "b", fmt="png", **kwargs)
    assert (a.bead_dir / "B1_7000rpm.avi").is_file()
    np.testing.assert_array_equal(
        _read_bead(a.bead_dir)[1][7000.0], _read_bead(b.bead_dir)[1][7000.0]
    )
    odd = RenderSettings(**{**TINY.to_dict(), "frame_shape": (121, 400)})
    with pytest.raises(SynthInputError, match="even size only, got 121 x 400; give an even --fr"):
        synthesize_bead(tmp_path / "c", fmt="avi", **{**kwargs, "settings": odd})


def test_binned_avi_of_an_odd_binned_size_is_cut_to_even(tmp_path):
    """Binned by 2, a 242 x 802 sensor gives 121 x 401 px: the AVI holds 120 x 400 (the last
    row and column dropped, as a region of interest), and truth.json says so, with the binned
    pixel size and a centre that is the one the frames were drawn at (the PNG of the same
    sensor, binned, has those pixels, and one row and column more)."""
    fine = RenderSettings(**{**TINY.to_dict(), "pixel_size_um": 5.0, "frame_shape": (242, 802)})
    kwargs = dict(rpm=[7000], **BEAD, settings=fine, binning=2, n_frames=1, n_transient=0,
                  source="biaxial", seed=3, jitter_px=0.0)  # fmt: skip
    a = synthesize_bead(tmp_path / "a", fmt="avi", **kwargs)
    truth = json.loads((a.bead_dir / "truth.json").read_text())
    assert truth["settings"]["frame_shape"] == [120, 400]
    assert truth["settings"]["pixel_size_um"] == 10.0
    assert truth["settings_before_binning"]["frame_shape"] == [242, 802]
    avi = _read_bead(a.bead_dir)[1][7000.0]
    assert avi.shape == (1, 120, 400)
    # the centre the frames were drawn at: the bead's intensity-weighted centre
    frame = avi[0].astype(float) - np.median(avi[0])
    rr, cc = np.mgrid[: frame.shape[0], : frame.shape[1]]
    weight = np.clip(frame, 0, None) * (frame > 0.3 * frame.max())
    centre = [(rr * weight).sum() / weight.sum(), (cc * weight).sum() / weight.sum()]
    assert truth["centre_px_rc"][1] == pytest.approx(centre[1], abs=0.1)  # along the axis


def test_explicit_shapes_and_binning(tmp_path):
    contours = (spheroid_contour_rz(120.0, 200.0), spheroid_contour_rz(100.0, 288.0))
    shapes = BeadShapes(rpm=(5000.0, 8000.0), contours_rz_um=contours, source="explicit")
    fine = RenderSettings(**{**TINY.to_dict(), "pixel_size_um": 5.0, "frame_shape": (240, 800)})
    out = synthesize_bead(
        tmp_path,
        shapes=shapes,
        settings=fine,
        binning=2,
        n_frames=1,
        n_transient=0,
        write_R0=False,
        name="X",
    )
    truth = out.truth
    assert truth["shape_source"] == "explicit" and truth["G0_Pa"] is None
    assert truth["settings"]["pixel_size_um"] == 10.0
    assert tuple(truth["settings"]["frame_shape"]) == (120, 400)
    assert truth["R0_um"] == pytest.approx((120.0**2 * 200.0) ** (1 / 3), rel=1e-6)
    exp = load_experiment(out.bead_dir)
    assert exp.sample.R0_um is None and exp.optics.pixel_size_um == 10.0
    b = binned_settings(fine, 2)
    assert b.full_well_e == 4 * fine.full_well_e and b.read_noise_e == 2 * fine.read_noise_e


def test_grouped_settings_write_the_same_bead_as_the_keywords(tmp_path):
    from sdt_pipeline.synth import (
        RecordingTiming,
        SynthCamera,
        SynthOutput,
        SynthSample,
        synthesize,
    )

    flat = synthesize_bead(
        tmp_path / "flat",
        rpm=[9000, 6000],
        **BEAD,
        viscosity_Pa_s=0.1,
        settings=TINY,
        tilt_deg=0.4,
        n_frames=2,
        n_transient=1,
        jitter_px=0.2,
        source="biaxial",
        seed=5,
        fmt="tiff",
        name="G",
        write_R0=False,
    )
    grouped = synthesize(
        tmp_path / "grouped",
        rpm=[9000, 6000],
        source="biaxial",
        seed=5,
        sample=SynthSample(**BEAD, viscosity_Pa_s=0.1),
        camera=SynthCamera(settings=TINY, tilt_deg=0.4),
        timing=RecordingTiming(n_frames=2, n_transient=1, jitter_px=0.2),
        output=SynthOutput(name="G", fmt="tiff", write_R0=False),
    )
    files = sorted(p.relative_to(flat.bead_dir) for p in flat.bead_dir.rglob("*"))
    assert files == sorted(p.relative_to(grouped.bead_dir) for p in grouped.bead_dir.rglob("*"))
    for rel in files:
        assert (flat.bead_dir / rel).read_bytes() == (grouped.bead_dir / rel).read_bytes()
    assert flat.truth == grouped.truth


def test_synth_names_and_physics_formulas():
    import sdt_pipeline.synth as synth
    from sdt_pipeline import physics
    from sdt_pipeline.synth import render

    assert render.RenderSettings is synth.RenderSettings
    assert synth.omega_rad_s is physics.omega_from_rpm
    omega = physics.omega_from_rpm([7000.0])
    bound_um = 1e6 * physics.buoyancy_bound_m(omega, delta_rho_kg_m3=903.0, rho_fluid_kg_m3=1900.0)
    got = buoyancy_offset_um([7000.0], rho_bead_kg_m3=997.0, rho_fluid_kg_m3=1900.0)
    assert got.tobytes() == bound_um.tobytes()


def test_synthesize_bead_rejects_bad_inputs(tmp_path):
    with pytest.raises(SynthInputError, match="G0_Pa"):
        synthesize_bead(
            tmp_path,
            rpm=[6000],
            G0_Pa=-1,
            Gamma_N_m=0.03,
            R0_um=100,
            settings=TINY,
            source="biaxial",
        )
    with pytest.raises(SynthInputError, match="denser"):
        synthesize_bead(
            tmp_path, rpm=[6000], **BEAD, rho_fluid_kg_m3=900.0, settings=TINY, source="biaxial"
        )
    with pytest.raises(SynthInputError, match="format"):
        synthesize_bead(tmp_path, rpm=[6000], **BEAD, settings=TINY, fmt="gif")
    with pytest.raises(SynthInputError, match="rpm"):
        synthesize_bead(tmp_path, rpm=[0], **BEAD, settings=TINY, source="biaxial")


@pytest.mark.fem
def test_fe_shapes_come_from_the_solver(tmp_path):
    import solver

    out = synthesize_bead(
        tmp_path,
        rpm=[6000, 12000],
        **BEAD,
        settings=TINY,
        n_frames=1,
        n_transient=0,
        source="fe",
        mesh="coarse",
    )
    truth = out.truth
    assert truth["shape_source"] == "fe" and truth["shape_detail"]["function"] == "solver.sweep"
    states = solver.sweep(truth["beta"], [r["alpha"] for r in truth["recordings"]], mesh="coarse")
    for rec, state in zip(truth["recordings"], states, strict=True):
        assert rec["aspect_ratio"] == pytest.approx(state.aspect_ratio, rel=1e-9)
        assert rec["d_min_um"] == pytest.approx(state.d_min * 150.0, rel=1e-9)


# ------------------------------------------------------------------------------------------
# the shipped sample_frames/
# ------------------------------------------------------------------------------------------

SAMPLE = Path(__file__).resolve().parents[1] / "sample_frames"
# the budget for the shipped examples (not sdt_results/): 20 MB for the beads, 25 MB since the
# liquid drop D1
SAMPLE_MAX_BYTES = 25_000_000


@pytest.mark.skipif(not (SAMPLE / "B1" / "truth.json").is_file(), reason="no sample_frames/")
def test_sample_frames_are_what_their_truth_says():
    folders = sorted(p.parent for p in SAMPLE.glob("*/truth.json"))
    shipped = [p for b in folders for p in b.rglob("*")] + list(SAMPLE.glob("*.*"))
    assert sum(p.stat().st_size for p in shipped if p.is_file()) < SAMPLE_MAX_BYTES
    # D1: the liquid drop (test_drop_e2e.py); R1: a drop's run (test_run.py)
    beads = [b for b in folders if b.name not in ("D1", "R1")]
    assert [b.name for b in beads] == ["B1", "B2"]
    truths = [json.loads((b / "truth.json").read_text()) for b in beads]
    assert truths[0]["G0_Pa"] != truths[1]["G0_Pa"]
    assert truths[0]["Gamma_N_m"] != truths[1]["Gamma_N_m"]
    for bead, truth in zip(beads, truths, strict=True):
        assert truth["synthetic"] and truth["shape_source"] == "fe"
        assert min(truth["rpm"]) >= 6000 and max(truth["rpm"]) <= 15000 and len(truth["rpm"]) >= 8
        exp = load_experiment(bead)
        assert [r.rpm for r in find_recordings(bead, exp)] == truth["rpm"]
        assert exp.optics.pixel_size_um == truth["settings"]["pixel_size_um"]
        assert exp.optics.refractive_index == truth["settings"]["refractive_index"]


@pytest.mark.skipif(not (SAMPLE / "B1" / "truth.json").is_file(), reason="no sample_frames/")
@pytest.mark.parametrize(("bead", "index"), [("B1", 0), ("B2", 7)])
def test_sample_recording_is_reproduced_from_its_truth(bead, index):
    """Re-render one shipped recording from its truth.json (stored contour, centre, offset,
    settings, seed): the same pixels, so the files are what this renderer makes and nothing
    altered them."""
    truth = json.loads((SAMPLE / bead / "truth.json").read_text())
    recs = truth["recordings"]
    rec = recs[index]
    settings = RenderSettings.from_dict(truth["settings"])
    before = RenderSettings.from_dict(truth["settings_before_binning"])
    assert settings == binned_settings(before, truth["binning"])
    # seeding as documented in synthesize: child k + 1 for the k-th speed
    seed = np.random.SeedSequence(truth["seed"]).spawn(len(recs) + 1)[index + 1]
    frames, table = render_recording(
        np.array(rec["contour_rz_um"]),
        rng=np.random.default_rng(seed),
        settings=settings,
        n_frames=rec["n_frames"],
        n_transient=rec["n_transient"],
        start_aspect_ratio=recs[index - 1]["aspect_ratio"] if index else 1.0,
        centre_px_rc=tuple(truth["centre_px_rc"]),
        tilt_deg=truth["tilt_deg"],
        offset_um=rec["offset_um"],
        transient_offset_um=truth["transient_offset_um"],
        jitter_px=truth["jitter_px"],
    )
    shipped = np.stack(list(read_frames(SAMPLE / bead / rec["path"])))
    np.testing.assert_array_equal(frames, shipped)
    assert table.to_dict(orient="records") == rec["frames"]


def test_table_shapes_are_the_tables_contours():
    import solver

    table = solver.load_table()
    bead = {"G0_Pa": 10.0, "Gamma_N_m": 0.03, "R0_um": 400.0}  # beta = 7.5, inside the table
    fluid = {"rho_bead_kg_m3": 997.0, "rho_fluid_kg_m3": 1900.0}
    shapes = bead_shapes([6000, 9000], **bead, **fluid, source="table")
    assert shapes.source == "table" and shapes.detail["function"].startswith("solver.load_table")
    for alpha, contour in zip(shapes.alpha, shapes.contours_rz_um, strict=True):
        np.testing.assert_allclose(contour, table.contour(alpha, shapes.beta) * 400.0)
    with pytest.raises(SynthInputError, match="model-table"):
        bead_shapes([6000], **BEAD, **fluid, source="table")  # beta = 20: beyond the table
    with pytest.raises(SynthInputError, match="source"):
        bead_shapes([6000], **bead, **fluid, source="exact")


# The shipped shapes (fine mesh) and a default-mesh solve agree far better than this; a larger
# gap means the solver changed and sample_frames/ must be regenerated (its README's commands).
SAMPLE_SHAPE_REL_TOL = 1e-3


@pytest.mark.fem
@pytest.mark.skipif(not (SAMPLE / "B1" / "truth.json").is_file(), reason="no sample_frames/")
def test_sample_shapes_are_the_current_solvers():
    import solver

    truth = json.loads((SAMPLE / "B1" / "truth.json").read_text())
    rec = truth["recordings"][-1]  # the most deformed
    state = solver.solve_state(rec["alpha"], truth["beta"], mesh="default")
    assert state.aspect_ratio == pytest.approx(rec["aspect_ratio"], rel=SAMPLE_SHAPE_REL_TOL)
    assert state.d_min * truth["R0_um"] == pytest.approx(rec["d_min_um"], rel=SAMPLE_SHAPE_REL_TOL)
