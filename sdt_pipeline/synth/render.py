"""One camera frame of a bead: pixel-integrated projection, PSF, background, dust, noise.

The optics and the ``(row, col)`` / ``(z, y)`` conventions are described in the package
docstring (:mod:`sdt_pipeline.synth`). :func:`render_frame` runs the steps in the order light
takes: the bead's path-length image (:mod:`~sdt_pipeline.synth.projection`), its signal
(brightness, PSF, illumination), the background (glow, capillary walls, dust), then the
camera (photon and read noise, quantisation).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import gaussian_filter

from sdt_pipeline.synth.geometry import ContourProfile, SynthInputError, contour_profile
from sdt_pipeline.synth.projection import bead_thickness_image, tilted_axis_vectors
from sdt_pipeline.synth.settings import RenderSettings, binned_settings

__all__ = [
    "RenderSettings",
    "binned_settings",
    "camera_counts",
    "frame_centre",
    "pixel_indices",
    "random_dust",
    "render_frame",
]


# Dust specks keep this many PSF-free pixels away from the bead's footprint so that they model
# dirt on the capillary in the background, not on the bead's edge (which no analysis could undo).
DUST_BEAD_CLEARANCE_PX = 12.0


# Dust specks: out-of-focus dirt a few µm across, Gaussian of this standard deviation range (px)
# and peak contrast range (fraction of full scale, either sign: scattering or absorbing).
DUST_SIGMA_PX = (0.8, 3.0)
DUST_AMPLITUDE = (0.05, 0.3)


# Random positions tried per speck before giving up on a crowded frame.
DUST_TRIES_PER_SPECK = 100


# Gaussian profiles (wall lines, dust, glow) are drawn out to this many standard deviations.
GAUSS_EXTENT_SIGMA = 5.0


def _gauss_line(dist_px: NDArray, sigma_px: float) -> NDArray:
    return np.exp(-0.5 * (dist_px / sigma_px) ** 2)


def _random_dust(
    settings: RenderSettings, rng: np.random.Generator, avoid: NDArray | None
) -> NDArray:
    """``n_dust`` specks as an (K, 4) array: row, col, sigma_px, amplitude (fraction of full
    scale, negative = dark), their centres at least ``DUST_BEAD_CLEARANCE_PX`` (Chebyshev) from
    the pixels of the boolean frame mask ``avoid``."""
    rows, cols = settings.frame_shape
    k = math.ceil(DUST_BEAD_CLEARANCE_PX)
    out = []
    for _ in range(DUST_TRIES_PER_SPECK * settings.n_dust):
        if len(out) == settings.n_dust:
            break
        r, c = rng.uniform(0, rows - 1), rng.uniform(0, cols - 1)
        ri, ci = round(r), round(c)
        if (
            avoid is not None
            and avoid[max(ri - k, 0) : ri + k + 1, max(ci - k, 0) : ci + k + 1].any()
        ):
            continue
        sigma = rng.uniform(*DUST_SIGMA_PX)
        amp = rng.uniform(*DUST_AMPLITUDE) * (1 if rng.random() < 0.5 else -1)
        out.append((r, c, sigma, amp))
    return np.array(out, dtype=float).reshape(-1, 4)


def random_dust(
    settings: RenderSettings, rng: np.random.Generator, *, avoid_mask: NDArray | None = None
) -> NDArray:
    """``settings.n_dust`` random dust specks for :func:`render_frame`'s ``dust_px_rc``.

    Parameters
    ----------
    settings : RenderSettings
        Frame shape and number of specks.
    rng : numpy.random.Generator
        Source of the positions, sizes and contrasts.
    avoid_mask : ndarray of bool, optional
        ``(row, col)`` frame mask the specks' centres keep ``DUST_BEAD_CLEARANCE_PX`` away from,
        typically where the bead is. Fewer specks come back if the free area is too small.

    Returns
    -------
    ndarray, shape (K, 4)
        Rows ``(row, col, sigma_px, amplitude)``; amplitude is a fraction of full scale,
        negative for a dark speck.
    """
    return _random_dust(settings, rng, avoid_mask)


def render_frame(
    contour_rz_um: ArrayLike,
    *,
    settings: RenderSettings | None = None,
    centre_px_rc: tuple[float, float] | None = None,
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    dust_px_rc: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
    exact: bool = False,
    noise: bool = True,
) -> NDArray:
    """Render one camera frame of a bead, a body of revolution about the capillary axis.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        The bead's meridian contour in µm, columns ``r, z``, from the pole ``(0, z_pole)`` to the
        equator (``z`` monotone; the body is mirrored about the equator's ``z``).
    settings : RenderSettings, optional
        Optics and camera; default ``RenderSettings()`` (the paper's set-up).
    centre_px_rc : (float, float), optional
        ``(row, col)`` (sub-pixel, pixel centres at integers) of the image of the point of the
        capillary axis at the bead's equator; default the frame centre.
    tilt_deg : float, optional
        Counter-clockwise (on screen) tilt of the capillary axis from ``settings.axis``.
    offset_um : float, optional
        True (unmagnified) offset of the bead's axis from the capillary axis along ``+y`` (for a
        horizontal axis, up the image), e.g. from buoyancy; the image shows ``n * offset_um``.
    dust_px_rc : (K, 4) array_like, optional
        Dust specks as rows ``(row, col, sigma_px, amplitude)`` with the amplitude a fraction of
        full scale (negative = dark). Default: ``settings.n_dust`` random specks away from the bead.
    rng : numpy.random.Generator, optional
        Source of all randomness (noise, random dust); required unless ``exact`` or
        (``noise=False`` and no random dust).
    exact : bool, optional
        Return only the pixel-averaged path length through the bead (µm, float64): no blur,
        background, walls, dust, noise or quantisation. For geometry tests.
    noise : bool, optional
        If False, return the expected signal (float64, ADU, clipped at full scale) without
        photon/read noise or quantisation.

    Returns
    -------
    ndarray, shape ``settings.frame_shape``
        ``(row, col)`` image: float64 path length (µm) if ``exact``; float64 ADU if not
        ``noise``; otherwise ``uint8``/``uint16`` counts.

    Notes
    -----
    A pixel at offset ``(Δrow, Δcol)`` from the centre has ``z = (Δrow, Δcol)·e_z × pixel_size``
    and apparent height ``y_app = (Δrow, Δcol)·e_y × pixel_size``, with the unit vectors of the
    package docstring (:mod:`sdt_pipeline.synth`); its path length is
    ``2 sqrt(r(z)² − (y_app/n − offset)²)``. Hence the sum of an ``exact`` frame times
    ``pixel_size²`` is ``n`` times the bead's volume.
    """
    s = settings if settings is not None else RenderSettings()
    prof = contour_profile(contour_rz_um)
    centre = frame_centre(s, centre_px_rc)
    if not (math.isfinite(tilt_deg) and math.isfinite(offset_um)):
        raise SynthInputError("tilt_deg and offset_um must be finite")
    needs_rng = not exact and (noise or (dust_px_rc is None and s.n_dust > 0))
    if needs_rng and rng is None:
        raise SynthInputError("render_frame: rng (a numpy.random.Generator) is required here")

    e_z, e_y = tilted_axis_vectors(s.axis, tilt_deg)
    bead, box = bead_thickness_image(
        prof,
        s.frame_shape,
        centre_rc=centre,
        e_z=e_z,
        e_y=e_y,
        pixel_size_um=s.pixel_size_um,
        n=s.refractive_index,
        offset_um=offset_um,
        supersample=s.supersample,
    )
    if exact:
        out = np.zeros(s.frame_shape)
        out[box] = bead
        return out

    signal = _bead_signal(bead, box, prof, s)
    background = _background(s, centre, e_y)
    if dust_px_rc is None:
        footprint = np.zeros(s.frame_shape, dtype=bool)
        footprint[box] = bead > 0
        dust = _random_dust(s, rng, footprint)
    else:
        dust = np.asarray(dust_px_rc, dtype=float).reshape(-1, 4)
    _add_dust(background, dust, s)
    expected = np.maximum(signal + background, 0.0)
    if not noise:
        return np.minimum(expected, float(s.max_value))
    return camera_counts(expected, s, rng)


def frame_centre(s: RenderSettings, centre_px_rc: tuple[float, float] | None) -> NDArray:
    """The ``(row, col)`` of the bead's centre: given, or the frame's centre."""
    rows, cols = s.frame_shape
    if centre_px_rc is None:
        return np.array([(rows - 1) / 2.0, (cols - 1) / 2.0])
    centre = np.asarray(centre_px_rc, dtype=float)
    if centre.shape != (2,) or not np.all(np.isfinite(centre)):
        raise SynthInputError(f"centre_px_rc: expected (row, col), got {centre_px_rc!r}")
    return centre


def _bead_signal(
    bead: NDArray, box: tuple[slice, slice], prof: ContourProfile, s: RenderSettings
) -> NDArray:
    """The bead's signal (ADU): path length times brightness, blurred by the PSF, times the
    uneven excitation across the field."""
    rows, cols = s.frame_shape
    full = float(s.max_value)
    r0_um = (3.0 * prof.volume_um3 / (4.0 * np.pi)) ** (1.0 / 3.0)
    adu_per_um = s.bead_peak_fraction * full / (2.0 * r0_um)
    sigma_px = s.psf_sigma_um / s.pixel_size_um
    signal = np.zeros((rows, cols))
    signal[box] = bead * adu_per_um
    if sigma_px > 0:
        # blur only the bead's box and the PSF's reach around it (the rest is zero)
        pad = math.ceil(GAUSS_EXTENT_SIGMA * sigma_px) + 1
        r0, r1 = max(box[0].start - pad, 0), min(box[0].stop + pad, rows)
        c0, c1 = max(box[1].start - pad, 0), min(box[1].stop + pad, cols)
        signal[r0:r1, c0:c1] = gaussian_filter(signal[r0:r1, c0:c1], sigma_px, mode="constant")
    if s.illumination_gradient_fraction:
        # excitation falls off across the field: the bead's brightness varies along the columns
        _, col_idx = pixel_indices(s)
        signal *= 1.0 + s.illumination_gradient_fraction * (col_idx / (cols - 1) - 0.5)
    return signal


def pixel_indices(s: RenderSettings) -> tuple[NDArray, NDArray]:
    """Row indices as a column and column indices as a row (float), for broadcasting."""
    rows, cols = s.frame_shape
    return np.arange(rows, dtype=float)[:, None], np.arange(cols, dtype=float)[None, :]


def _background(s: RenderSettings, centre: NDArray, e_y: NDArray) -> NDArray:
    """Uniform background, the uneven glow and the capillary-wall lines (ADU)."""
    rows, cols = s.frame_shape
    full = float(s.max_value)
    row_idx, col_idx = pixel_indices(s)
    # uneven glow: one broad Gaussian (stray light), separable in rows and cols
    glow_sigma = s.glow_sigma_frac * math.hypot(rows, cols)
    gr, gc = s.glow_centre_frac_rc[0] * rows, s.glow_centre_frac_rc[1] * cols
    glow_r = np.exp(-0.5 * ((row_idx - gr) / glow_sigma) ** 2)
    glow_c = np.exp(-0.5 * ((col_idx - gc) / glow_sigma) ** 2)
    background = full * (s.background_fraction + s.glow_fraction * glow_r * glow_c)
    # capillary walls: apparent heights ±n R_c from the axis (n h is invariant across the lens)
    if s.wall_fraction > 0:
        y_px = (row_idx - centre[0]) * e_y[0] + (col_idx - centre[1]) * e_y[1]
        wall_px = s.refractive_index * 0.5 * s.capillary_diameter_um / s.pixel_size_um
        wall_sigma_px = max(s.wall_sigma_um / s.pixel_size_um, 0.5)
        for side in (-1.0, 1.0):
            dist = y_px - side * wall_px
            near = np.abs(dist) < GAUSS_EXTENT_SIGMA * wall_sigma_px  # the line is thin
            background[near] += full * s.wall_fraction * _gauss_line(dist[near], wall_sigma_px)
    return background


def dust_specks(dust: NDArray, s: RenderSettings) -> Iterator[tuple[slice, slice, float, NDArray]]:
    """Each dust speck's window in the frame, its amplitude and unit Gaussian there.

    ``dust`` rows are ``row, col, sigma_px, amplitude``; specks wholly off the frame are skipped.
    The bead renderer adds them to the background, the backlit one multiplies the light.
    """
    rows, cols = s.frame_shape
    row_idx, col_idx = pixel_indices(s)
    for dr_, dc_, ds_, da_ in dust:
        ext = math.ceil(GAUSS_EXTENT_SIGMA * ds_) + 1
        r0, r1 = max(int(dr_) - ext, 0), min(int(dr_) + ext + 1, rows)
        c0, c1 = max(int(dc_) - ext, 0), min(int(dc_) + ext + 1, cols)
        if r0 >= r1 or c0 >= c1:
            continue
        d2 = (row_idx[r0:r1] - dr_) ** 2 + (col_idx[:, c0:c1] - dc_) ** 2
        yield slice(r0, r1), slice(c0, c1), da_, np.exp(-0.5 * d2 / ds_**2)


def _add_dust(background: NDArray, dust: NDArray, s: RenderSettings) -> None:
    """Add the Gaussian dust specks (rows ``row, col, sigma_px, amplitude``) in place."""
    full = float(s.max_value)
    for rs, cs, da_, gauss in dust_specks(dust, s):
        background[rs, cs] += full * da_ * gauss


def camera_counts(expected: NDArray, s: RenderSettings, rng: np.random.Generator) -> NDArray:
    """Photon (Poisson) and read noise on the expected ADU, quantised and saturated."""
    full = float(s.max_value)
    gain = s.full_well_e / full  # electrons per ADU
    electrons = rng.poisson(expected * gain).astype(float)
    if s.read_noise_e > 0:
        electrons += rng.normal(0.0, s.read_noise_e, size=electrons.shape)
    counts = np.clip(np.rint(electrons / gain), 0, full)
    return counts.astype(np.uint8 if s.bit_depth == 8 else np.uint16)
