"""A backlit drop as a camera records it: a second image model, independent of :mod:`~.brightfield`.

The other backlit renderer derives its rim from the angle of incidence on the drop's surface;
this one knows nothing of rays. It is the *sharp silhouette of the true profile* (the apparent
outline: heights across the axis magnified by ``n``), sampled ``supersample²`` times per pixel,
with the transmission inside a function of the inward distance ``d`` (px) from the silhouette
(a Euclidean distance transform of the supersampled mask), then averaged to pixels and blurred
by a Gaussian PSF. Rim models (:data:`RIM_MODELS`), ``T_e`` the level at the edge, ``T_c`` the
core's, ``w`` :attr:`BacklitCamera.rim_width_px`:

- ``flat``: ``T_e`` for ``d < w``, then ``T_c`` (``thin``: the same with ``w = 2`` px;
  ``thick``: with ``w`` three times as wide);
- ``ramp``: ``T_e + (T_c − T_e) min(d / w, 1)``;
- ``exponential``: ``T_c − (T_c − T_e) exp(−d / w)`` (light recovering inward);

optionally a bright lensing spot at the drop's centre (a Gaussian of ``lens_spot`` times the
light). A satellite droplet (a sphere on the axis beyond one pole) has the same rim. The camera:
the light times a radial vignetting ``1 − v (r / r_corner)²`` and the capillary's dark wall
lines, dust specks, photon and read noise in linear electrons, then the camera's response
``full × (x / full)^γ`` (γ = 1: linear; 0.45: sRGB-like) and quantisation to 8 or 16 bits.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import distance_transform_edt, gaussian_filter

from sdt_pipeline.synth.geometry import SynthInputError
from sdt_pipeline.synth.render import GAUSS_EXTENT_SIGMA, dust_specks
from sdt_pipeline.synth.settings import RenderSettings

__all__ = ["RIM_MODELS", "BacklitCamera", "render_backlit_camera_frame"]

#: The rim models of :class:`BacklitCamera` (see the module docstring).
RIM_MODELS = ("flat", "thin", "thick", "ramp", "exponential")
# The thin rim's width (px) and the thick rim's factor on rim_width_px.
THIN_RIM_PX, THICK_RIM_FACTOR = 2.0, 3.0


@dataclass(frozen=True)
class BacklitCamera:
    """How the camera-like backlit model draws the drop (on top of :class:`RenderSettings`).

    Attributes
    ----------
    rim : str
        One of :data:`RIM_MODELS`.
    rim_width_px : float
        ``w``: the flat or ramp rim's width, the exponential's 1/e length (px).
    edge_level, core_level : float
        Transmission just inside the silhouette and in the core (1 = background).
    lens_spot : float
        Peak of the bright lensing spot at the centre (fraction of the light; 0: none).
    lens_spot_sigma_frac : float
        Its standard deviation, fraction of the drop's apparent half-width.
    gamma : float
        Camera response exponent (1 linear; 0.45-1).
    vignetting : float
        Fraction of the light lost at the frame's corners (radial, quadratic).
    illumination_fraction : float
        The light at the frame's centre, fraction of full scale (linear).
    satellite_radius_um, satellite_gap_um : float
        A satellite droplet on the axis beyond the drop's right (+z) pole: its radius (0: none)
        and the gap between the two.
    wall_transmission : float
        Transmission at the centre of the capillary's wall lines.
    supersample : int
        Samples per pixel side.
    """

    rim: str = "exponential"
    rim_width_px: float = 3.0
    edge_level: float = 0.05
    core_level: float = 0.8
    lens_spot: float = 0.0
    lens_spot_sigma_frac: float = 0.15
    gamma: float = 1.0
    vignetting: float = 0.0
    illumination_fraction: float = 0.75
    satellite_radius_um: float = 0.0
    satellite_gap_um: float = 40.0
    wall_transmission: float = 0.4
    supersample: int = 4

    def __post_init__(self) -> None:
        checks = [
            (self.rim in RIM_MODELS, f"rim must be one of {RIM_MODELS}"),
            (self.rim_width_px > 0, "rim_width_px must be > 0"),
            (0 <= self.edge_level <= 1 and self.core_level >= 0, "levels must be >= 0"),
            (self.lens_spot >= 0 and self.lens_spot_sigma_frac > 0, "lens_spot must be >= 0"),
            (0.2 <= self.gamma <= 1.5, "gamma must be in [0.2, 1.5]"),
            (0 <= self.vignetting < 1, "vignetting must be in [0, 1)"),
            (self.illumination_fraction > 0, "illumination_fraction must be > 0"),
            (self.satellite_radius_um >= 0 and self.satellite_gap_um >= 0, "satellite >= 0"),
            (0 <= self.wall_transmission <= 1, "wall_transmission must be in [0, 1]"),
            (int(self.supersample) == self.supersample >= 1, "supersample must be an int >= 1"),
        ]
        for ok, message in checks:
            if not ok:
                raise SynthInputError(f"BacklitCamera: {message}")

    def to_dict(self) -> dict:
        """The look as a JSON-ready dict (for ``truth.json``), with ``model``."""
        return {"model": "camera", **asdict(self)}

    def transmission(self, d_px: NDArray) -> NDArray:
        """The rim model at inward distances ``d_px`` (px, ≥ 0) from the silhouette."""
        e, c, w = self.edge_level, self.core_level, self.rim_width_px
        if self.rim == "ramp":
            return e + (c - e) * np.minimum(d_px / w, 1.0)
        if self.rim == "exponential":
            return c - (c - e) * np.exp(-d_px / w)
        width = {"thin": THIN_RIM_PX, "thick": THICK_RIM_FACTOR * w}.get(self.rim, w)
        return np.where(d_px < width, e, c)


def _r2_of(contour_rz_um: NDArray) -> tuple[NDArray, NDArray]:
    """``|z|`` (increasing) and ``r²`` of a pole-to-equator contour (``r²`` is smooth at the
    pole, where ``r`` is not: linear interpolation in it is accurate)."""
    r, z = contour_rz_um[:, 0], np.abs(contour_rz_um[:, 1])
    order = np.argsort(z)
    return z[order], (r * r)[order]


def _inside(z_um: NDArray, y_um: NDArray, zs: NDArray, r2s: NDArray) -> NDArray:
    """Points inside the body of revolution (``z`` from its centre, ``y`` true height)."""
    az = np.abs(z_um)
    r2 = np.interp(az, zs, r2s, right=-1.0)
    return (r2 > y_um * y_um) & (az <= zs[-1])


def _silhouette(
    contour: NDArray, s: RenderSettings, look: BacklitCamera, frame: dict
) -> tuple[NDArray, tuple[slice, slice]]:
    """The drop's (and satellite's) pixel-averaged transmission over its box, and the box."""
    zs, r2s = _r2_of(contour)
    e_z, e_y, centre = frame["e_z"], frame["e_y"], frame["centre"]
    px, n, k = s.pixel_size_um, s.refractive_index, int(look.supersample)
    half_z = zs[-1] + 2 * look.satellite_radius_um + look.satellite_gap_um
    half_y = n * (math.sqrt(r2s.max()) + abs(frame["offset_um"]))
    pad = GAUSS_EXTENT_SIGMA * s.psf_sigma_um / px + 6.0
    ext = np.abs(np.outer([half_z / px, 0], e_z)) + np.abs(np.outer([0, half_y / px], e_y))
    reach = ext.sum(axis=0) + pad
    lo = np.clip(np.floor(centre - reach).astype(int), 0, s.frame_shape)
    hi = np.clip(np.ceil(centre + reach).astype(int) + 1, 0, s.frame_shape)
    box = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
    sub = (np.arange(k) + 0.5) / k - 0.5
    rr = (np.arange(lo[0], hi[0])[:, None] + sub[None, :]).ravel() - centre[0]
    cc = (np.arange(lo[1], hi[1])[:, None] + sub[None, :]).ravel() - centre[1]
    dr, dc = np.meshgrid(rr, cc, indexing="ij")
    z = (dr * e_z[0] + dc * e_z[1]) * px
    y = (dr * e_y[0] + dc * e_y[1]) * px / n - frame["offset_um"]
    mask = _inside(z, y, zs, r2s)
    if look.satellite_radius_um > 0:
        zc = zs[-1] + look.satellite_gap_um + look.satellite_radius_um
        mask |= (z - zc) ** 2 + y * y < look.satellite_radius_um**2
    dist = distance_transform_edt(mask) / k  # to the nearest outside sample, px
    trans = np.where(mask, look.transmission(np.maximum(dist - 0.5 / k, 0.0)), 1.0)
    if look.lens_spot > 0:
        sig = look.lens_spot_sigma_frac * half_y / px
        spot = look.lens_spot * np.exp(-0.5 * (dr**2 + dc**2) / sig**2)
        trans = np.where(mask, trans + spot, trans)
    shape = (hi[0] - lo[0], k, hi[1] - lo[1], k)
    return trans.reshape(shape).mean(axis=(1, 3)), box


def _light(s: RenderSettings, look: BacklitCamera, centre: NDArray, e_y: NDArray) -> NDArray:
    """The linear light (ADU): illumination, vignetting and the capillary's wall lines."""
    rows, cols = s.frame_shape
    r = np.arange(rows, dtype=float)[:, None] - (rows - 1) / 2
    c = np.arange(cols, dtype=float)[None, :] - (cols - 1) / 2
    corner2 = ((rows - 1) / 2) ** 2 + ((cols - 1) / 2) ** 2
    light = s.max_value * look.illumination_fraction * (1 - look.vignetting * (r * r + c * c)
                                                        / corner2)  # fmt: skip
    y_px = (r + (rows - 1) / 2 - centre[0]) * e_y[0] + (c + (cols - 1) / 2 - centre[1]) * e_y[1]
    wall_px = s.refractive_index * 0.5 * s.capillary_diameter_um / s.pixel_size_um
    sigma = max(s.wall_sigma_um / s.pixel_size_um, 0.5)
    for side in (-1.0, 1.0):
        g = np.exp(-0.5 * ((y_px - side * wall_px) / sigma) ** 2)
        light = light * (1.0 - (1.0 - look.wall_transmission) * g)
    return light


def _encode(linear: NDArray, s: RenderSettings, look: BacklitCamera, rng) -> NDArray:
    """Noise in linear electrons, the camera's response curve, quantisation."""
    full = float(s.max_value)
    if rng is not None:
        gain = s.full_well_e / full
        electrons = rng.poisson(np.maximum(linear, 0.0) * gain).astype(float)
        electrons += rng.normal(0.0, s.read_noise_e, size=electrons.shape)
        linear = electrons / gain
    encoded = full * (np.clip(linear, 0.0, full) / full) ** look.gamma
    if rng is None:
        return encoded
    return np.rint(encoded).astype(np.uint8 if s.bit_depth == 8 else np.uint16)


def render_backlit_camera_frame(
    contour_rz_um: ArrayLike,
    *,
    settings: RenderSettings,
    look: BacklitCamera,
    centre_px_rc: tuple[float, float],
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    dust_px_rc: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
) -> NDArray:
    """Render one backlit frame with the camera-like model (see the module docstring).

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Meridian contour (``r, z`` µm, pole to equator; dense).
    settings : RenderSettings
        Pixel size, frame, ``n``, axis, capillary, PSF (``psf_sigma_um``), bit depth, noise.
    look : BacklitCamera
        Rim model, camera response, vignetting, satellite.
    centre_px_rc, tilt_deg, offset_um
        Where the drop is (as for :func:`~sdt_pipeline.synth.render_frame`).
    dust_px_rc : (K, 4) array_like, optional
        Dust specks ``(row, col, sigma_px, amplitude)``, multiplying the light.
    rng : numpy.random.Generator, optional
        For the noise; without it the expected encoded signal (float) comes back.

    Returns
    -------
    ndarray
        ``settings.frame_shape`` counts (uint8 / uint16), or float without ``rng``.
    """
    phi = math.radians(tilt_deg) - (0.5 * math.pi if settings.axis == "vertical" else 0.0)
    e_z = np.array([-math.sin(phi), math.cos(phi)])
    e_y = np.array([-math.cos(phi), -math.sin(phi)])
    centre = np.asarray(centre_px_rc, dtype=float)
    frame = {"e_z": e_z, "e_y": e_y, "centre": centre, "offset_um": float(offset_um)}
    drop, box = _silhouette(np.asarray(contour_rz_um, float), settings, look, frame)
    sigma_px = settings.psf_sigma_um / settings.pixel_size_um
    if sigma_px > 0:
        drop = 1.0 + gaussian_filter(drop - 1.0, sigma_px, mode="constant")
    linear = _light(settings, look, centre, e_y)
    linear[box] *= drop
    if dust_px_rc is not None:
        for rs, cs, amp, gauss in dust_specks(np.asarray(dust_px_rc, float).reshape(-1, 4),
                                              settings):  # fmt: skip
            linear[rs, cs] *= 1.0 + amp * gauss
    return _encode(linear, settings, look, rng)
