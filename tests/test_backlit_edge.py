"""The backlit edge against the true silhouette, on an image model that is neither of our
renderers': the rim from a ray model (the light the drop's surface refracts out of
an objective's aperture, a smooth recovery inward) seen through a defocus PSF (a disk
convolved with a narrow Gaussian, not the detector's Gaussian), written here. The outline must
sit within the edge systematic the analysis states (``EDGE_COMMON_PX``, at 2.5 σ), and each
frame's Γ within 2.5 of its errors; also, with the camera's gamma declared, on the camera-like
renders of every rim model."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sdt_pipeline.config import Optics
from sdt_pipeline.drop.edge_error import EDGE_COMMON_PX, EDGE_DIFFERENTIAL_PX
from sdt_pipeline.drop.frame import measure_drop_frame
from sdt_pipeline.synth import BacklitCamera
from sdt_pipeline.synth.drop import drop_contour_rz_um, render_drop_frame
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import omega_rad_s

PX, N, GAMMA, DRHO, RADIUS = 3.2, 1.333, 5e-3, 200.0, 250.0
SHAPE, CENTRE, K = (300, 420), (149.62, 209.37), 4  # frame, drop centre (px), supersampling


def _ray_rim(cos_i: np.ndarray, m: float = 1.1, aperture_rad: float = 0.3) -> np.ndarray:
    """Transmission at incidence ``θi`` on the surface: a ray parallel to the view is bent by
    about ``2 (θi − θt)`` (``sin θt = sin θi / m``) and collected when that is within the
    objective's aperture (a soft one, 20 % of it wide)."""
    from scipy.special import erfc

    ti = np.arccos(np.clip(cos_i, 0.0, 1.0))
    bend = 2.0 * (ti - np.arcsin(np.sin(ti) / m))
    return 0.04 + 0.85 * 0.5 * erfc((bend - aperture_rad) / (np.sqrt(2) * 0.2 * aperture_rad))


def _ray_frame(rpm: float, *, gamma: float, rng) -> tuple[np.ndarray, float, float]:
    """An 8-bit frame of the drop (axis horizontal), its true length and width (µm). The ray
    along the view meets the surface ``x² + y² = r(z)²`` at ``cos θi = √(1 − y²/r²) / √(1 +
    r′²)``; heights across the axis are seen magnified by ``n``."""
    contour, shape, apex = drop_contour_rz_um(
        Gamma_N_m=GAMMA, delta_rho_kg_m3=DRHO, radius_um=RADIUS, omega_rad_s=omega_rad_s(rpm)
    )
    rs, zs = contour[::-1, 0], contour[::-1, 1]  # equator (z = 0) to pole
    slope = np.gradient(rs, zs)
    rows = np.abs((np.arange(SHAPE[0] * K) + 0.5) / K - 0.5 - CENTRE[0])[:, None] * PX / N
    cols = np.abs((np.arange(SHAPE[1] * K) + 0.5) / K - 0.5 - CENTRE[1])[None, :] * PX
    radius = np.interp(cols, zs, rs, right=0.0)
    r_slope = np.interp(cols, zs, slope, right=-1e6)
    inside = rows < radius
    cos_i = np.sqrt(np.clip(1 - (rows / np.maximum(radius, 1e-9)) ** 2, 0, 1))
    cos_i /= np.sqrt(1 + r_slope**2)
    trans = np.where(inside, _ray_rim(cos_i), 1.0).astype(np.float32)
    # the defocus PSF: a disk of 1.1 px radius convolved with a 0.5 px Gaussian (supersampled)
    rad = 1.1 * K
    yy, xx = np.mgrid[-int(rad) - 1 : int(rad) + 2, -int(rad) - 1 : int(rad) + 2]
    disk = (yy**2 + xx**2 <= rad**2).astype(np.float32)
    blurred = cv2.filter2D(trans, -1, disk / disk.sum(), borderType=cv2.BORDER_REPLICATE)
    blurred = cv2.GaussianBlur(blurred, (0, 0), 0.5 * K, borderType=cv2.BORDER_REPLICATE)
    light = blurred.reshape(SHAPE[0], K, SHAPE[1], K).mean(axis=(1, 3)) * 0.8 * 255
    electrons = rng.poisson(light * 20000 / 255).astype(float) + rng.normal(0, 5, light.shape)
    lin = np.clip(electrons * 255 / 20000, 0, 255)
    img = np.rint(255 * (lin / 255) ** gamma).astype(np.uint8)
    return img, shape.length * apex, shape.diameter * apex


@pytest.mark.parametrize(("gamma", "declared"), [(1.0, True), (0.6, True), (0.6, False)])
def test_edge_on_a_ray_model_rim_through_a_defocus_psf(gamma, declared):
    mode = "brightfield" if declared else "brightfield, response not declared"
    rng = np.random.default_rng(4)
    for rpm in (8000.0, 20000.0):
        img, length, width = _ray_frame(rpm, gamma=gamma, rng=rng)
        optics = Optics(pixel_size_um=PX, refractive_index=N, axis="horizontal",
                        imaging="brightfield",
                        camera_gamma=gamma if declared else None)  # fmt: skip
        row = measure_drop_frame(
            img,
            optics=optics,
            imaging="brightfield",
            omega_rad_s=float(omega_rad_s(rpm)),
            delta_rho_kg_m3=DRHO,
        )
        assert row["usable"], row["note"]
        off_l = (row["d_max_um"] - length) / PX / 2
        off_w = (row["d_min_um"] - width) * N / PX / 2
        bound = 2.5 * (EDGE_COMMON_PX[mode] + EDGE_DIFFERENTIAL_PX[mode] / 2)
        assert abs(off_l) < bound and abs(off_w) < bound, (rpm, off_l, off_w)
        err = row["Gamma_err_mN_m"]
        assert abs(row["Gamma_mN_m"] - 1e3 * GAMMA) < 2.5 * err, (rpm, row["Gamma_mN_m"], err)


CAMERA_LOOKS = {
    "ramp": BacklitCamera(rim="ramp", rim_width_px=6),
    "thin, gamma 0.45": BacklitCamera(rim="thin", gamma=0.45),
    "exponential, gamma 0.6, vignetting": BacklitCamera(
        rim="exponential", rim_width_px=2.5, gamma=0.6, vignetting=0.35
    ),
}


@pytest.mark.parametrize("name", list(CAMERA_LOOKS))
def test_declared_gamma_edge_within_its_systematic(name):
    """The camera-like renders with the camera's response declared: the outline within 2.5 of
    the stated edge systematic (caps and sides), Γ within 2.5 of its error."""
    look = CAMERA_LOOKS[name]
    s = RenderSettings(pixel_size_um=PX, frame_shape=(300, 420), refractive_index=N,
                       bit_depth=8, psf_sigma_um=1.4 * PX, capillary_diameter_um=1350.0,
                       full_well_e=20000.0, read_noise_e=5.0)  # fmt: skip
    omega = float(omega_rad_s(20000.0))
    contour, shape, apex = drop_contour_rz_um(
        Gamma_N_m=GAMMA, delta_rho_kg_m3=DRHO, radius_um=RADIUS, omega_rad_s=omega
    )
    img = render_drop_frame(contour, imaging="brightfield", settings=s, look=look,
                            centre_px_rc=(149.7, 209.6), rng=np.random.default_rng(1))  # fmt: skip
    optics = Optics(pixel_size_um=PX, refractive_index=N, axis="horizontal",
                    imaging="brightfield", camera_gamma=look.gamma)  # fmt: skip
    row = measure_drop_frame(img, optics=optics, imaging="brightfield", omega_rad_s=omega,
                             delta_rho_kg_m3=DRHO)  # fmt: skip
    assert row["usable"], row["note"]
    off_l = (row["d_max_um"] - shape.length * apex) / PX / 2
    off_w = (row["d_min_um"] - shape.diameter * apex) * N / PX / 2
    bound = 2.5 * (EDGE_COMMON_PX["brightfield"] + EDGE_DIFFERENTIAL_PX["brightfield"] / 2)
    assert abs(off_l) < bound and abs(off_w) < bound, (off_l, off_w)
    assert abs(row["Gamma_mN_m"] - 1e3 * GAMMA) < 2.5 * row["Gamma_err_mN_m"]
