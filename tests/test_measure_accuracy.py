"""Accuracy targets of the frame analysis, on renders with known truth:
aspect ratio within 0.3 % (median over frames, realistic noise, d in [1, 6]), R0 within 0.5 %,
offset within 1 px, a 3° tilt changing d by less than 0.1 %."""

from __future__ import annotations

import numpy as np
import pytest

from sdt_pipeline.config import Optics
from sdt_pipeline.measure import aspect_ratio_rel_accuracy, measure_recording
from sdt_pipeline.synth import (
    RenderSettings,
    bead_shapes,
    binned_settings,
    contour_volume_um3,
    render_frame,
    spheroid_contour_rz,
)

SETTINGS = RenderSettings()  # the paper's camera, 8-bit, photon + read noise, glow, dust, walls
OPTICS = Optics(SETTINGS.pixel_size_um, SETTINGS.refractive_index, "horizontal")
R0_UM = 730.0
N_FRAMES = 2  # per case: each 2600 x 1950 render takes ~1.5 s
ONE_PX_TRUE_UM = SETTINGS.pixel_size_um / SETTINGS.refractive_index


def truth(contour):
    r, z = contour[:, 0], contour[:, 1]
    return (z.max() - z.min()) / r.max(), (3 * contour_volume_um3(contour) / (4 * np.pi)) ** (1 / 3)


def run(contour, *, seed, tilt_deg=0.0, offset_um=0.0, settings=SETTINGS, flags=""):
    rng = np.random.default_rng(seed)
    frames = [
        render_frame(contour, settings=settings, rng=rng, tilt_deg=tilt_deg, offset_um=offset_um)
        for _ in range(N_FRAMES)
    ]
    df = measure_recording(frames, optics=OPTICS, rpm=9000)
    assert df["usable"].all() and (df["flags"] == flags).all()
    return df


@pytest.fixture(scope="module")
def fe_contours():
    """Finite-element shapes (the shipped model table) from d ≈ 1.1 to d ≈ 6."""
    shapes = bead_shapes(
        [2000, 8000, 14000],
        G0_Pa=3.0,
        Gamma_N_m=0.01,
        R0_um=R0_UM,
        rho_bead_kg_m3=997,
        rho_fluid_kg_m3=1900,
        source="table",
    )
    return shapes.contours_rz_um


@pytest.mark.parametrize("index", [0, 1, 2])
def test_fe_shapes(fe_contours, index):
    contour = fe_contours[index]
    d_true, r0_true = truth(contour)
    df = run(contour, seed=100 + index, offset_um=4.0)
    assert df["aspect_ratio"].median() == pytest.approx(d_true, rel=3e-3)
    assert df["R0_um"].median() == pytest.approx(r0_true, rel=5e-3)
    assert df["offset_um"].median() == pytest.approx(4.0, abs=ONE_PX_TRUE_UM)


def test_fe_shapes_span_the_required_range(fe_contours):
    ds = [truth(c)[0] for c in fe_contours]
    assert ds[0] < 1.2 and ds[-1] > 5.5


@pytest.mark.parametrize("d", [1.0, 6.0])
def test_spheroids_at_the_ends_of_the_range(d):
    b = R0_UM / d ** (1 / 3)
    df = run(spheroid_contour_rz(b, d * b), seed=int(10 * d))
    assert df["aspect_ratio"].median() == pytest.approx(d, rel=3e-3)
    assert df["R0_um"].median() == pytest.approx(R0_UM, rel=5e-3)


@pytest.mark.parametrize("walls", [True, False])
def test_tilt_of_three_degrees_changes_d_by_less_than_0p1_percent(fe_contours, walls):
    contour = fe_contours[1]
    d_true, _ = truth(contour)
    settings = RenderSettings(wall_fraction=SETTINGS.wall_fraction if walls else 0.0)
    df = run(
        contour,
        seed=7,
        tilt_deg=3.0,
        offset_um=-6.0,
        settings=settings,
        flags="" if walls else "no_axis",
    )
    assert df["aspect_ratio"].median() == pytest.approx(d_true, rel=1e-3)
    assert df["axis_angle_deg"].median() == pytest.approx(-3.0, abs=0.1)
    if walls:
        assert df["offset_um"].median() == pytest.approx(-6.0, abs=ONE_PX_TRUE_UM)
    else:
        assert df["no_axis"].all() and df["offset_um"].isna().all()


def test_vertical_capillary_found_automatically(fe_contours):
    contour = fe_contours[1]
    d_true, r0_true = truth(contour)
    settings = RenderSettings(
        axis="vertical", frame_shape=(1950, 2600)
    )  # axis across the long side
    rng = np.random.default_rng(21)
    frames = [render_frame(contour, settings=settings, rng=rng, offset_um=5.0)]
    auto = Optics(SETTINGS.pixel_size_um, SETTINGS.refractive_index, "auto")
    df = measure_recording(frames, optics=auto, rpm=9000)
    assert df["flags"].iloc[0] == ""
    assert df["axis_angle_deg"].iloc[0] == pytest.approx(90.0, abs=0.1)
    assert df["aspect_ratio"].iloc[0] == pytest.approx(d_true, rel=3e-3)
    assert df["R0_um"].iloc[0] == pytest.approx(r0_true, rel=5e-3)
    assert df["offset_um"].iloc[0] == pytest.approx(5.0, abs=ONE_PX_TRUE_UM)


@pytest.fixture(scope="module")
def coarse_contour():
    """A neo-Hookean bead (R0 800 µm) at 12000 rpm, d ≈ 3.0: the shape whose d the edge model
    biased most at coarse pixels."""
    shapes = bead_shapes(
        [12000],
        G0_Pa=10.0,
        Gamma_N_m=0.03,
        R0_um=800.0,
        rho_bead_kg_m3=997,
        rho_fluid_kg_m3=1900,
        source="table",
    )
    return shapes.contours_rz_um[0]


@pytest.mark.parametrize(
    ("binning", "camera"),
    [
        (4, {}),  # 9.2 µm pixels: ~87 px across R0
        (4, {"psf_sigma_um": 6.0}),
        (4, {"bit_depth": 16, "bead_peak_fraction": 0.4}),
        (2, {"psf_sigma_um": 6.0}),
    ],
)
def test_stated_accuracy_of_d_covers_the_edge_bias_at_coarse_pixels(
    coarse_contour, binning, camera
):
    settings = binned_settings(RenderSettings(**camera), binning)
    optics = Optics(settings.pixel_size_um, settings.refractive_index, "horizontal")
    rng = np.random.default_rng(binning)
    frames = [render_frame(coarse_contour, settings=settings, rng=rng) for _ in range(4)]
    df = measure_recording(frames, optics=optics, rpm=12000)
    bias = df["aspect_ratio"].median() / truth(coarse_contour)[0] - 1.0
    pixel_um = settings.pixel_size_um / settings.refractive_index
    assert abs(bias) <= aspect_ratio_rel_accuracy(pixel_um, df["d_min_um"])
