"""The backlit drop's ``low_contrast`` flag against the truth of the renders: a thin or ramp
rim through a linear camera stands far out of the noise (the coarse image's figures read it
some 4 noise levels deep: a false alarm), while a faint rim is still flagged; and a linear
camera's background, flat to within a grey level, leaves the coarse image's noise measurable
(its rounded block means had no spread: the drop was often not found at all)."""

from __future__ import annotations

import numpy as np
import pytest

from sdt_pipeline.config import Optics
from sdt_pipeline.drop.frame import measure_drop_frame
from sdt_pipeline.image.polarity import coarse_residual
from sdt_pipeline.image.segment import pixels_per_coarse
from sdt_pipeline.measure.frame import LOW_SNR
from sdt_pipeline.synth import BacklitCamera
from sdt_pipeline.synth.drop import drop_contour_rz_um, render_drop_frame
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import omega_rad_s

PX, N = 4.6, 1.333


def _measure(look: BacklitCamera, frame_shape, *, full_well_e: float, read_noise_e: float,
             rpm: float = 4000.0):  # fmt: skip
    """One 8-bit linear frame of a 400 µm drop at ``rpm``, measured; its settings."""
    s = RenderSettings(pixel_size_um=PX, frame_shape=frame_shape, refractive_index=N,
                       full_well_e=full_well_e, read_noise_e=read_noise_e, n_dust=0)  # fmt: skip
    omega = float(omega_rad_s(rpm))
    contour, _, _ = drop_contour_rz_um(
        Gamma_N_m=1.5e-3, delta_rho_kg_m3=268.0, radius_um=400.0, omega_rad_s=omega
    )
    centre = ((frame_shape[0] - 1) / 2 + 0.3, (frame_shape[1] - 1) / 2 + 0.2)
    img = render_drop_frame(contour, imaging="brightfield", settings=s, look=look,
                            centre_px_rc=centre, rng=np.random.default_rng(1))  # fmt: skip
    optics = Optics(pixel_size_um=PX, refractive_index=N, axis="horizontal",
                    imaging="brightfield", camera_gamma=1.0)  # fmt: skip
    row = measure_drop_frame(img, optics=optics, imaging="brightfield", omega_rad_s=omega,
                             delta_rho_kg_m3=268.0)  # fmt: skip
    return row, s


def _true_noise_dn(level_dn: float, s: RenderSettings) -> float:
    """One pixel's noise (DN, 8 bit) at ``level_dn``: shot, read and rounding noise."""
    gain = 255.0 / s.full_well_e
    return float(np.sqrt(level_dn * gain + (s.read_noise_e * gain) ** 2 + 1 / 12))


@pytest.mark.parametrize(
    "look",
    [BacklitCamera(rim="thin"), BacklitCamera(rim="ramp", rim_width_px=6)],
    ids=["thin", "ramp"],
)
def test_thin_and_ramp_rims_through_a_linear_camera_are_not_low_contrast(look):
    # 1200 px wide: a coarse image of 4 x 4 blocks (every other row), integer-rounded
    row, s = _measure(look, (600, 1200), full_well_e=40000.0, read_noise_e=20.0)
    assert row["usable"], row["note"]
    assert not row["low_contrast"], row["snr"]
    background = look.illumination_fraction * 255  # DN at the frame's centre
    noise = background * row["contrast"] / row["snr"]  # the measure's noise, per pixel
    assert noise == pytest.approx(_true_noise_dn(background, s), rel=0.2)
    # the rim is at most edge_level of the light (blurred: a little less deep)
    assert 0.7 * (1 - look.edge_level) < row["contrast"] < 1 - look.edge_level


@pytest.mark.parametrize("frame_shape", [(300, 1200), (300, 420)])
def test_a_faint_rim_is_still_low_contrast(frame_shape):
    look = BacklitCamera(rim="flat", rim_width_px=5, edge_level=0.85, core_level=0.95)
    row, s = _measure(look, frame_shape, full_well_e=5000.0, read_noise_e=10.0)
    assert row["low_contrast"] and row["snr"] < LOW_SNR, row["snr"]
    background = look.illumination_fraction * 255
    true_snr = (1 - look.edge_level) * background / _true_noise_dn(background, s)
    assert row["snr"] == pytest.approx(true_snr, rel=0.3)  # ~ 13: blurred, a little less


def test_the_coarse_noise_of_a_flat_integer_frame_is_measured():
    """A background of 191 ± 1.1 grey levels in 8 bit, 4 x 4 blocks of every other row: its
    rounded block means are mostly one value (they gave the whole frame's spread, or none)."""
    sigma = 1.1
    frame = np.random.default_rng(0).normal(191.0, sigma, (400, 1200)).round().astype(np.uint8)
    frame[150:250, 500:700] = 40  # an object, left out of the noise
    res = coarse_residual(frame)
    true = np.sqrt(sigma**2 + 1 / 12) / np.sqrt(pixels_per_coarse(res.factor))
    assert res.factor == 4 and res.noise == pytest.approx(true, rel=0.1)


@pytest.mark.parametrize("rpm", [4000.0, 5000.0])
def test_a_thin_rim_through_a_linear_camera_is_found(rpm):
    """Of a 400 x 1200 frame (4 x 4 coarse blocks) the drop was not found."""
    look = BacklitCamera(rim="thin")
    row, _ = _measure(look, (400, 1200), full_well_e=40000.0, read_noise_e=20.0, rpm=rpm)
    assert row["usable"] and not row["no_bead"], row["note"]
    assert not row["low_contrast"], row["snr"]
