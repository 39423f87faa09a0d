"""One backlit (brightfield) camera frame of a drop: a dark-rimmed silhouette on a bright field.

A transparent drop seen in transmission refracts the light: rays that meet its surface at
grazing incidence leave the objective's aperture, so the drop's outline shows as a dark rim
around a bright core. The model (a reasonable one, not ray tracing): the angle of incidence of
the line-of-sight ray at apparent height ``y_app`` above the axis and position ``z`` along it,
on the body of revolution of radius profile ``r(z)``, has

    cos²θ = (r² − y²) / (r² + (r r')²),    y = y_app / n − offset,

(the surface normal of ``y² + x² = r(z)²``); where ``cos θ`` is below a critical value the
pixel is dark (``rim_transmission``), elsewhere inside the drop it is ``core_transmission``,
outside 1. The critical value is set by :attr:`BrightfieldLook.rim_fraction`, the rim's width at
the equator as a fraction of the local radius (its width around a sphere is then the same
everywhere; at the poles of a long drop it follows the caps' curvature). Pixels are averaged
over their area (supersampled where a boundary crosses them), the transmission is blurred by the
PSF, multiplied by an uneven illumination, the capillary's walls (dark lines at ``±n R_c``) and
dust, then the camera adds photon and read noise and quantises. The optics and the ``(row,
col)`` / ``(z, y)`` conventions are those of :mod:`sdt_pipeline.synth`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import binary_dilation, gaussian_filter

from sdt_pipeline.synth.geometry import ContourProfile, SynthInputError, contour_profile
from sdt_pipeline.synth.projection import tilted_axis_vectors
from sdt_pipeline.synth.render import (
    GAUSS_EXTENT_SIGMA,
    camera_counts,
    dust_specks,
    frame_centre,
    pixel_indices,
)
from sdt_pipeline.synth.settings import RenderSettings

__all__ = ["BrightfieldLook", "render_brightfield_frame"]


@dataclass(frozen=True)
class BrightfieldLook:
    """How a backlit drop and its capillary look (on top of :class:`RenderSettings`' camera).

    Attributes
    ----------
    illumination_fraction : float
        The bright background (light through the fluid), fraction of full scale.
    rim_fraction : float
        Width of the dark rim at the equator, fraction of the local (apparent) radius.
    rim_transmission, core_transmission : float
        Transmission of the rim and of the core (1 = as bright as the background).
    wall_transmission : float
        Transmission at the centre of a wall line (dark: the glass refracts the light away).
    wall_sigma_um : float
        Half-width (standard deviation) of the wall lines (µm, apparent).
    supersample : int
        Samples per pixel side where a boundary crosses the pixel.
    """

    illumination_fraction: float = 0.7
    rim_fraction: float = 0.15
    rim_transmission: float = 0.15
    core_transmission: float = 0.95
    wall_transmission: float = 0.35
    wall_sigma_um: float = 8.0
    supersample: int = 16

    def __post_init__(self) -> None:
        checks = [
            (self.illumination_fraction > 0, "illumination_fraction must be > 0"),
            (0 < self.rim_fraction < 1, "rim_fraction must be in (0, 1)"),
            (self.rim_transmission >= 0, "rim_transmission must be >= 0"),
            (self.core_transmission >= 0, "core_transmission must be >= 0"),
            (0 <= self.wall_transmission <= 1, "wall_transmission must be in [0, 1]"),
            (self.wall_sigma_um > 0, "wall_sigma_um must be > 0"),
            (int(self.supersample) == self.supersample >= 1, "supersample must be an int >= 1"),
        ]
        for ok, message in checks:
            if not ok:
                raise SynthInputError(f"BrightfieldLook: {message}")

    @property
    def critical_cos2(self) -> float:
        """``cos²θ`` below which a ray is lost: ``1 − (1 − rim_fraction)²`` (equator: y/r)."""
        return 1.0 - (1.0 - self.rim_fraction) ** 2

    def to_dict(self) -> dict:
        """The look as a JSON-ready dict (for ``truth.json``)."""
        return asdict(self)


@dataclass(frozen=True)
class _Geometry:
    """Where the drop is: its profile, centre (px), axis vectors, pixel size, n, offset (µm)."""

    prof: ContourProfile
    centre: NDArray
    e_z: NDArray
    e_y: NDArray
    pixel_size_um: float
    n: float
    offset_um: float


def _transmission(g: _Geometry, dr: NDArray, dc: NDArray, look: BrightfieldLook) -> NDArray:
    """The drop's transmission at points ``(dr, dc)`` px from the centre (1 outside)."""
    z = (dr * g.e_z[0] + dc * g.e_z[1]) * g.pixel_size_um
    y = (dr * g.e_y[0] + dc * g.e_y[1]) * g.pixel_size_um / g.n - g.offset_um
    s = np.abs(z).ravel()
    r2 = g.prof.r2_at(s).reshape(z.shape)
    inside = r2 > y * y
    out = np.ones(z.shape)
    if not inside.any():
        return out
    s_in = s.reshape(z.shape)[inside]
    # r r' = (d r²/ds) / 2: finite at the pole, where r' itself diverges
    rr1 = 0.5 * g.prof.r2.derivative()(np.minimum(s_in, g.prof.half_length_um))
    rr1 = np.nan_to_num(rr1)
    cos2 = (r2[inside] - y[inside] ** 2) / (r2[inside] + rr1**2)
    out[inside] = np.where(cos2 < look.critical_cos2, look.rim_transmission, look.core_transmission)
    return out


def _box(g: _Geometry, shape: tuple[int, int], pad_px: float) -> tuple[slice, slice]:
    """The frame box holding the drop's footprint plus ``pad_px``."""
    half_z = g.prof.half_length_um / g.pixel_size_um
    half_y = g.n * (g.prof.r_max_um + abs(g.offset_um)) / g.pixel_size_um
    corners = np.array(
        [g.centre + sz * half_z * g.e_z + sy * half_y * g.e_y for sz in (-1, 1) for sy in (-1, 1)]
    )
    lo = np.clip(np.floor(corners.min(axis=0) - pad_px).astype(int), 0, shape)
    hi = np.clip(np.ceil(corners.max(axis=0) + pad_px).astype(int) + 1, 0, shape)
    return slice(lo[0], hi[0]), slice(lo[1], hi[1])


def _drop_image(g: _Geometry, box: tuple[slice, slice], look: BrightfieldLook) -> NDArray:
    """Pixel-averaged transmission over ``box`` (supersampled where its corners disagree)."""
    rows = np.arange(box[0].start, box[0].stop, dtype=float) - g.centre[0]
    cols = np.arange(box[1].start, box[1].stop, dtype=float) - g.centre[1]
    if rows.size == 0 or cols.size == 0:
        return np.ones((rows.size, cols.size))
    cr, cc = np.meshgrid(np.append(rows, rows[-1] + 1) - 0.5, np.append(cols, cols[-1] + 1) - 0.5,
                         indexing="ij")  # fmt: skip
    corner = _transmission(g, cr, cc, look)
    lo = np.minimum.reduce([corner[:-1, :-1], corner[1:, :-1], corner[:-1, 1:], corner[1:, 1:]])
    hi = np.maximum.reduce([corner[:-1, :-1], corner[1:, :-1], corner[:-1, 1:], corner[1:, 1:]])
    mixed = binary_dilation(lo != hi, iterations=1)
    dr, dc = np.meshgrid(rows, cols, indexing="ij")
    img = _transmission(g, dr, dc, look)
    k = look.supersample
    sub = (np.arange(k) + 0.5) / k - 0.5
    br, bc = dr[mixed], dc[mixed]
    acc = np.zeros(br.shape)
    for u in sub:  # one row of sub-samples at a time: bounded memory
        acc += _transmission(g, br[:, None] + u, bc[:, None] + sub[None, :], look).sum(axis=1)
    img[mixed] = acc / (k * k)
    return img


def _walls_and_light(
    s: RenderSettings, look: BrightfieldLook, centre: NDArray, e_y: NDArray
) -> NDArray:
    """The illumination (ADU) times the walls' transmission, over the whole frame."""
    rows, cols = s.frame_shape
    full = float(s.max_value)
    row_idx, col_idx = pixel_indices(s)
    glow_sigma = s.glow_sigma_frac * math.hypot(rows, cols)
    gr, gc = s.glow_centre_frac_rc[0] * rows, s.glow_centre_frac_rc[1] * cols
    glow = np.exp(-0.5 * ((row_idx - gr) / glow_sigma) ** 2) * np.exp(
        -0.5 * ((col_idx - gc) / glow_sigma) ** 2
    )
    light = full * look.illumination_fraction * (1.0 + s.glow_fraction * (glow - 0.5))
    y_px = (row_idx - centre[0]) * e_y[0] + (col_idx - centre[1]) * e_y[1]
    wall_px = s.refractive_index * 0.5 * s.capillary_diameter_um / s.pixel_size_um
    sigma_px = max(look.wall_sigma_um / s.pixel_size_um, 0.5)
    for side in (-1.0, 1.0):
        dist = y_px - side * wall_px
        near = np.abs(dist) < GAUSS_EXTENT_SIGMA * sigma_px
        light = np.where(
            near,
            light * (1.0 - (1.0 - look.wall_transmission) * np.exp(-0.5 * (dist / sigma_px) ** 2)),
            light,
        )
    return np.broadcast_to(light, s.frame_shape).copy()


def _apply_dust(frame: NDArray, dust: NDArray, s: RenderSettings) -> None:
    """Dust specks as multiplicative Gaussians (amplitude: fraction of the light), in place."""
    for rs, cs, da_, gauss in dust_specks(dust, s):
        frame[rs, cs] *= 1.0 + da_ * gauss


def render_brightfield_frame(
    contour_rz_um: ArrayLike,
    *,
    settings: RenderSettings | None = None,
    look: BrightfieldLook | None = None,
    centre_px_rc: tuple[float, float] | None = None,
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    dust_px_rc: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    exact: bool = False,
    noise: bool = True,
) -> NDArray:
    """Render one backlit camera frame of a drop, a body of revolution about the capillary axis.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Meridian contour in µm (``r, z``, pole to equator), as for
        :func:`~sdt_pipeline.synth.render_frame` (pass a dense one: the silhouette is its
        monotone cubic interpolant).
    settings : RenderSettings, optional
        Optics and camera (pixel size, frame, ``n``, axis, capillary, PSF, bit depth, noise,
        ``glow_fraction`` as the relative unevenness of the light).
    look : BrightfieldLook, optional
        Rim, core, illumination and walls (default ``BrightfieldLook()``).
    centre_px_rc, tilt_deg, offset_um : optional
        Where the drop is, as for :func:`~sdt_pipeline.synth.render_frame`.
    dust_px_rc : (K, 4) array_like, optional
        Dust specks ``(row, col, sigma_px, amplitude)``, the amplitude a fraction of the light
        (negative: dark); default none.
    rng : numpy.random.Generator, optional
        Required for the noise.
    exact : bool, optional
        Return only the drop's pixel-averaged transmission (1 outside, no blur, light or walls).
    noise : bool, optional
        If False, return the expected signal (float64 ADU, clipped at full scale).

    Returns
    -------
    ndarray, shape ``settings.frame_shape``
        ``(row, col)``: float64 transmission if ``exact``, float64 ADU if not ``noise``, else
        ``uint8``/``uint16`` counts.
    """
    s = settings if settings is not None else RenderSettings()
    lk = look if look is not None else BrightfieldLook()
    if not (math.isfinite(tilt_deg) and math.isfinite(offset_um)):
        raise SynthInputError("tilt_deg and offset_um must be finite")
    if noise and not exact and rng is None:
        raise SynthInputError(
            "render_brightfield_frame: rng (a numpy.random.Generator) is required"
        )
    e_z, e_y = tilted_axis_vectors(s.axis, tilt_deg)
    centre = frame_centre(s, centre_px_rc)
    g = _Geometry(contour_profile(contour_rz_um), centre, e_z, e_y, s.pixel_size_um,
                  s.refractive_index, float(offset_um))  # fmt: skip
    sigma_px = s.psf_sigma_um / s.pixel_size_um
    pad = GAUSS_EXTENT_SIGMA * sigma_px + 3.0
    box = _box(g, s.frame_shape, pad)
    drop = _drop_image(g, box, lk)
    if exact:
        out = np.ones(s.frame_shape)
        out[box] = drop
        return out
    if sigma_px > 0:  # the PSF blurs the transmission's departure from 1 (zero beyond the box)
        drop = 1.0 + gaussian_filter(drop - 1.0, sigma_px, mode="constant")
    frame = _walls_and_light(s, lk, centre, e_y)
    frame[box] *= drop
    if dust_px_rc is not None:
        _apply_dust(frame, np.asarray(dust_px_rc, dtype=float).reshape(-1, 4), s)
    expected = np.maximum(frame, 0.0)
    if not noise:
        return np.minimum(expected, float(s.max_value))
    return camera_counts(expected, s, rng)
