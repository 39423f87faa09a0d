"""One camera frame of a bead: pixel-integrated projection, PSF, background, dust, noise.

The optics and the ``(row, col)`` / ``(z, y)`` conventions are described in the package
docstring (:mod:`sdt_pipeline.synth`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import binary_dilation, gaussian_filter

from sdt_pipeline.synth.geometry import SynthInputError, _Profile, _profile

__all__ = [
    "RenderSettings",
    "binned_settings",
    "random_dust",
    "render_frame",
]


# Pixels within this many pixels of one that the bead's edge crosses are integrated in strips
# (exact across the axis, `supersample` strips along it): the path length's square-root edge
# is too curved there for a low-order rule. Beyond it the interior rule below is enough.
EDGE_BAND_PX = 3.0


# Gauss–Legendre nodes per pixel side in the interior, where the path length is smooth: the
# 2 × 2 rule is exact for cubics; measured errors are ~1e-6 of the local value (tests).
INTERIOR_GAUSS_NODES = 2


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


@dataclass(frozen=True)
class RenderSettings:
    """Optics and camera of a synthetic SDT set-up (defaults: the paper's camera and fluid).

    Parameters
    ----------
    pixel_size_um : float
        Object-side pixel size along the capillary axis (µm per pixel).
    frame_shape : tuple of int
        ``(rows, cols)`` of the frame.
    refractive_index : float
        Refractive index ``n`` of the outer fluid: the magnification across the axis.
    axis : {"horizontal", "vertical"}
        Orientation of the capillary axis in the image (horizontal = along the columns).
    capillary_diameter_um : float
        Inner diameter of the capillary; its walls are drawn at apparent heights ``±n R_c``.
    psf_sigma_um : float
        Standard deviation of the Gaussian PSF, object side (µm); 0 = no blur.
    bit_depth : {8, 16}
        Bits per pixel of the output frames.
    full_well_e : float
        Electrons at full scale (sets the gain ``full_well_e / (2**bit_depth − 1)`` e⁻/ADU and so
        the photon noise).
    read_noise_e : float
        Standard deviation of the Gaussian read noise (electrons).
    bead_peak_fraction : float
        Signal, as a fraction of full scale, of a path length equal to the diameter ``2 R0`` of the
        bead's volume-equivalent sphere (so the brightness per µm of bead is the same at every
        rpm). Above about 1 the bead's centre saturates.
    background_fraction : float
        Uniform background (dark level plus fluid fluorescence), fraction of full scale.
    illumination_gradient_fraction : float
        Relative change of the bead's brightness from the left to the right edge of the frame
        (uneven excitation; the bead's signal is multiplied by ``1 + f (col/(cols − 1) − ½)``).
    glow_fraction : float
        Peak of a broad Gaussian glow (uneven illumination), fraction of full scale.
    glow_centre_frac_rc : tuple of float
        Centre of the glow as fractions of ``(rows, cols)``.
    glow_sigma_frac : float
        Standard deviation of the glow as a fraction of the frame diagonal.
    wall_fraction : float
        Peak of the faint capillary-wall lines, fraction of full scale.
    wall_sigma_um : float
        Half-width (standard deviation) of the wall lines (µm, apparent).
    n_dust : int
        Number of random dust specks drawn when a frame's dust is not given.
    supersample : int
        Strips of constant ``z`` per pixel in the edge band (across ``y`` the pixel integral is
        exact).
    """

    pixel_size_um: float = 2.3
    frame_shape: tuple[int, int] = (1950, 2600)
    refractive_index: float = 1.299
    axis: Literal["horizontal", "vertical"] = "horizontal"
    capillary_diameter_um: float = 3250.0
    psf_sigma_um: float = 2.5
    bit_depth: int = 8
    full_well_e: float = 10000.0
    read_noise_e: float = 10.0
    bead_peak_fraction: float = 0.7
    background_fraction: float = 0.04
    illumination_gradient_fraction: float = 0.1
    glow_fraction: float = 0.05
    glow_centre_frac_rc: tuple[float, float] = (0.35, 0.6)
    glow_sigma_frac: float = 0.4
    wall_fraction: float = 0.04
    wall_sigma_um: float = 4.0
    n_dust: int = 6
    supersample: int = 32

    def __post_init__(self) -> None:
        rows, cols = self.frame_shape
        checks = [
            (self.pixel_size_um > 0, "pixel_size_um must be > 0"),
            (
                int(rows) == rows and int(cols) == cols and rows >= 8 and cols >= 8,
                "frame_shape must be two integers >= 8",
            ),
            (self.refractive_index >= 1.0, "refractive_index must be >= 1"),
            (self.axis in ("horizontal", "vertical"), "axis must be 'horizontal' or 'vertical'"),
            (self.capillary_diameter_um > 0, "capillary_diameter_um must be > 0"),
            (self.psf_sigma_um >= 0, "psf_sigma_um must be >= 0"),
            (self.bit_depth in (8, 16), "bit_depth must be 8 or 16"),
            (self.full_well_e > 0, "full_well_e must be > 0"),
            (self.read_noise_e >= 0, "read_noise_e must be >= 0"),
            (self.bead_peak_fraction > 0, "bead_peak_fraction must be > 0"),
            (self.background_fraction >= 0, "background_fraction must be >= 0"),
            (
                abs(self.illumination_gradient_fraction) < 2,
                "illumination_gradient_fraction must be in (-2, 2)",
            ),
            (self.glow_fraction >= 0, "glow_fraction must be >= 0"),
            (self.glow_sigma_frac > 0, "glow_sigma_frac must be > 0"),
            (self.wall_fraction >= 0, "wall_fraction must be >= 0"),
            (self.wall_sigma_um > 0, "wall_sigma_um must be > 0"),
            (int(self.n_dust) == self.n_dust and self.n_dust >= 0, "n_dust must be an int >= 0"),
            (
                int(self.supersample) == self.supersample and self.supersample >= 1,
                "supersample must be an int >= 1",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise SynthInputError(f"RenderSettings: {message}")
        object.__setattr__(self, "frame_shape", (int(rows), int(cols)))

    @property
    def max_value(self) -> int:
        """Full-scale value of the output frames (``2**bit_depth − 1``)."""
        return 2**self.bit_depth - 1

    def to_dict(self) -> dict:
        """The settings as a JSON-ready dict (for ``truth.json``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> RenderSettings:
        """Settings from :meth:`to_dict`'s output (e.g. ``truth.json``, where tuples are lists)."""
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise SynthInputError(f"RenderSettings: unknown keys {sorted(unknown)}")
        fixed = dict(data)
        for key in ("frame_shape", "glow_centre_frac_rc"):
            if key in fixed:
                fixed[key] = tuple(fixed[key])
        return cls(**fixed)


def binned_settings(settings: RenderSettings, binning: int) -> RenderSettings:
    """Settings of a camera read out with ``binning × binning`` pixels summed into one.

    The pixel size grows and the frame shrinks by ``binning``; the summed pixel collects
    ``binning²`` times the electrons and ``binning`` times the read noise, scaled back to the
    same bit depth (so the photon noise in ADU falls by ``binning``). Optical lengths (PSF, wall
    width) are object-side and unchanged.

    Parameters
    ----------
    settings : RenderSettings
        The unbinned camera.
    binning : int
        Pixels per side summed (1 = unchanged).

    Returns
    -------
    RenderSettings
    """
    if not (int(binning) == binning and binning >= 1):
        raise SynthInputError(f"binning: must be an int >= 1, got {binning!r}")
    b = int(binning)
    if b == 1:
        return settings
    rows, cols = settings.frame_shape
    return RenderSettings(
        **{
            **settings.to_dict(),
            "pixel_size_um": settings.pixel_size_um * b,
            "frame_shape": (rows // b, cols // b),
            "full_well_e": settings.full_well_e * b * b,
            "read_noise_e": settings.read_noise_e * b,
        }
    )


def _axis_vectors(axis: str, tilt_deg: float) -> tuple[NDArray, NDArray]:
    """Unit vectors ``e_z`` and ``e_y`` in (row, col) pixel components."""
    phi = math.radians(tilt_deg) - (0.5 * math.pi if axis == "vertical" else 0.0)
    e_z = np.array([-math.sin(phi), math.cos(phi)])  # (d_row, d_col)
    e_y = np.array([-math.cos(phi), -math.sin(phi)])
    return e_z, e_y


def _chord_integral(u: NDArray, r2: NDArray) -> NDArray:
    """``∫_0^u 2 sqrt(R² − x²) dx`` with ``u`` clipped to ``[−R, R]`` (``R² = r2``)."""
    big_r = np.sqrt(r2)
    with np.errstate(divide="ignore", invalid="ignore"):
        uc = np.clip(u, -big_r, big_r)
        ratio = np.where(big_r > 0, uc / np.where(big_r > 0, big_r, 1.0), 0.0)
    return uc * np.sqrt(np.maximum(r2 - uc**2, 0.0)) + r2 * np.arcsin(np.clip(ratio, -1.0, 1.0))


def _thickness_at(
    prof: _Profile,
    dr: NDArray,
    dc: NDArray,
    *,
    e_z: NDArray,
    e_y: NDArray,
    pixel_size_um: float,
    n: float,
    offset_um: float,
) -> NDArray:
    """Path length (µm) at the points ``(dr, dc)`` (px from the centre)."""
    z = (dr * e_z[0] + dc * e_z[1]) * pixel_size_um
    y_true = (dr * e_y[0] + dc * e_y[1]) * pixel_size_um / n - offset_um
    return 2.0 * np.sqrt(np.maximum(prof.r2_at(z) - y_true**2, 0.0))


def _pixel_average(
    prof: _Profile,
    dr: NDArray,
    dc: NDArray,
    *,
    e_z: NDArray,
    e_y: NDArray,
    pixel_size_um: float,
    n: float,
    offset_um: float,
    nodes: NDArray,
    weights: NDArray,
) -> NDArray:
    """Average path length (µm) over the pixels centred at ``(dr, dc)`` (px from the centre).

    The pixel square is cut into strips of constant ``z`` (quadrature ``nodes``/``weights`` on
    ``[−1, 1]`` across its ``z`` extent); along each strip the integral of the path length over
    ``y`` is exact (``_chord_integral``), which captures the square-root edge.
    """
    p = pixel_size_um
    z0 = dr * e_z[0] + dc * e_z[1]  # pixel centre, px
    y0 = dr * e_y[0] + dc * e_y[1]
    half_zeta = 0.5 * (abs(e_z[0]) + abs(e_z[1]))
    total = np.zeros_like(z0, dtype=float)
    area = 0.0
    for x, w in zip(nodes, weights, strict=True):
        zeta = half_zeta * x
        # η-interval of the strip inside the pixel: |ζ e_z[k] + η e_y[k]| <= ½ for k = row, col
        lo, hi = -np.inf, np.inf
        empty = False
        for k in (0, 1):
            if abs(e_y[k]) < 1e-12:
                empty = empty or abs(zeta * e_z[k]) > 0.5
                continue
            a = (-0.5 - zeta * e_z[k]) / e_y[k]
            b = (0.5 - zeta * e_z[k]) / e_y[k]
            lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
        if empty or hi <= lo:
            continue
        r2 = prof.r2_at((z0 + zeta) * p)
        u_hi = ((y0 + hi) * p) / n - offset_um
        u_lo = ((y0 + lo) * p) / n - offset_um
        # ∫ t dη = (n / p) ∫ t du over the strip
        total += w * (n / p) * (_chord_integral(u_hi, r2) - _chord_integral(u_lo, r2))
        area += w * (hi - lo)
    # dividing by the quadrature's own pixel area (exactly 1 px² in the limit) removes the
    # error of integrating the strip lengths of a tilted square with few strips
    return total / area


def _bead_thickness_image(
    prof: _Profile,
    shape: tuple[int, int],
    *,
    centre_rc: NDArray,
    e_z: NDArray,
    e_y: NDArray,
    pixel_size_um: float,
    n: float,
    offset_um: float,
    supersample: int,
) -> tuple[NDArray, tuple[slice, slice]]:
    """Pixel-averaged path length (µm) over the bead's bounding box; returns it and the box."""
    p = pixel_size_um
    half_z = prof.half_length_um / p
    half_y = n * prof.r_max_um / p
    centre_y = n * offset_um / p
    corners = np.array(
        [
            centre_rc + sz * half_z * e_z + (centre_y + sy * half_y) * e_y
            for sz in (-1, 1)
            for sy in (-1, 1)
        ]
    )
    margin = 2.0  # px beyond the footprint, so the box's border pixels are fully outside
    lo = np.floor(corners.min(axis=0) - margin).astype(int)
    hi = np.ceil(corners.max(axis=0) + margin).astype(int) + 1
    lo = np.clip(lo, 0, np.array(shape))
    hi = np.clip(hi, 0, np.array(shape))
    box = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
    rows = np.arange(lo[0], hi[0], dtype=float)
    cols = np.arange(lo[1], hi[1], dtype=float)
    if rows.size == 0 or cols.size == 0:
        return np.zeros((rows.size, cols.size)), box

    def inside_at(dr: NDArray, dc: NDArray) -> NDArray:
        z = (dr * e_z[0] + dc * e_z[1]) * p
        y_true = (dr * e_y[0] + dc * e_y[1]) * p / n - offset_um
        return prof.r2_at(z) - y_true**2 > 0

    # which pixels touch the bead, and which are near its edge (their corners disagree)
    cr, cc = np.meshgrid(
        np.append(rows, rows[-1] + 1.0) - 0.5 - centre_rc[0],
        np.append(cols, cols[-1] + 1.0) - 0.5 - centre_rc[1],
        indexing="ij",
    )
    inside = inside_at(cr, cc)
    n_inside = inside[:-1, :-1].astype(int) + inside[1:, :-1] + inside[:-1, 1:] + inside[1:, 1:]
    edge = (n_inside > 0) & (n_inside < 4)
    band = binary_dilation(edge, iterations=math.ceil(EDGE_BAND_PX)) if edge.any() else edge
    interior = (n_inside == 4) & ~band
    dr, dc = np.meshgrid(rows - centre_rc[0], cols - centre_rc[1], indexing="ij")
    img = np.zeros(dr.shape)
    geometry = {"e_z": e_z, "e_y": e_y, "pixel_size_um": p, "n": n, "offset_um": offset_um}
    # smooth interior: tensor Gauss–Legendre over the pixel square (no edge inside it)
    gl_x, gl_w = np.polynomial.legendre.leggauss(INTERIOR_GAUSS_NODES)
    di, dj = dr[interior], dc[interior]
    acc = np.zeros(di.shape)
    for xu, wu in zip(gl_x, gl_w, strict=True):
        for xv, wv in zip(gl_x, gl_w, strict=True):
            acc += 0.25 * wu * wv * _thickness_at(prof, di + 0.5 * xu, dj + 0.5 * xv, **geometry)
    img[interior] = acc
    # edge band: midpoint rule on `supersample` strips (the strip integral has kinks there)
    k = supersample
    mid_x = (np.arange(k) + 0.5) / k * 2.0 - 1.0
    mid_w = np.full(k, 2.0 / k)
    img[band] = _pixel_average(prof, dr[band], dc[band], nodes=mid_x, weights=mid_w, **geometry)
    return img, box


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
    prof = _profile(contour_rz_um)
    rows, cols = s.frame_shape
    if centre_px_rc is None:
        centre = np.array([(rows - 1) / 2.0, (cols - 1) / 2.0])
    else:
        centre = np.asarray(centre_px_rc, dtype=float)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise SynthInputError(f"centre_px_rc: expected (row, col), got {centre_px_rc!r}")
    if not (math.isfinite(tilt_deg) and math.isfinite(offset_um)):
        raise SynthInputError("tilt_deg and offset_um must be finite")
    needs_rng = not exact and (noise or (dust_px_rc is None and s.n_dust > 0))
    if needs_rng and rng is None:
        raise SynthInputError("render_frame: rng (a numpy.random.Generator) is required here")

    e_z, e_y = _axis_vectors(s.axis, tilt_deg)
    n = s.refractive_index
    bead, box = _bead_thickness_image(
        prof,
        (rows, cols),
        centre_rc=centre,
        e_z=e_z,
        e_y=e_y,
        pixel_size_um=s.pixel_size_um,
        n=n,
        offset_um=offset_um,
        supersample=s.supersample,
    )
    if exact:
        out = np.zeros((rows, cols))
        out[box] = bead
        return out

    full = float(s.max_value)
    r0_um = (3.0 * prof.volume_um3 / (4.0 * np.pi)) ** (1.0 / 3.0)
    adu_per_um = s.bead_peak_fraction * full / (2.0 * r0_um)
    sigma_px = s.psf_sigma_um / s.pixel_size_um
    signal = np.zeros((rows, cols))
    signal[box] = bead * adu_per_um
    if sigma_px > 0:
        pad = math.ceil(GAUSS_EXTENT_SIGMA * sigma_px) + 1
        r0, r1 = max(box[0].start - pad, 0), min(box[0].stop + pad, rows)
        c0, c1 = max(box[1].start - pad, 0), min(box[1].stop + pad, cols)
        signal[r0:r1, c0:c1] = gaussian_filter(signal[r0:r1, c0:c1], sigma_px, mode="constant")

    row_idx = np.arange(rows, dtype=float)[:, None]
    col_idx = np.arange(cols, dtype=float)[None, :]
    if s.illumination_gradient_fraction:
        # excitation falls off across the field: the bead's brightness varies along the columns
        signal *= 1.0 + s.illumination_gradient_fraction * (col_idx / (cols - 1) - 0.5)
    # uneven glow: one broad Gaussian (stray light), separable in rows and cols
    glow_sigma = s.glow_sigma_frac * math.hypot(rows, cols)
    gr, gc = s.glow_centre_frac_rc[0] * rows, s.glow_centre_frac_rc[1] * cols
    glow_r = np.exp(-0.5 * ((row_idx - gr) / glow_sigma) ** 2)
    glow_c = np.exp(-0.5 * ((col_idx - gc) / glow_sigma) ** 2)
    background = full * (s.background_fraction + s.glow_fraction * glow_r * glow_c)
    # capillary walls: apparent heights ±n R_c from the axis (n h is invariant across the lens)
    if s.wall_fraction > 0:
        y_px = (row_idx - centre[0]) * e_y[0] + (col_idx - centre[1]) * e_y[1]
        wall_px = n * 0.5 * s.capillary_diameter_um / s.pixel_size_um
        wall_sigma_px = max(s.wall_sigma_um / s.pixel_size_um, 0.5)
        for side in (-1.0, 1.0):
            dist = y_px - side * wall_px
            near = np.abs(dist) < GAUSS_EXTENT_SIGMA * wall_sigma_px  # the line is thin
            background[near] += full * s.wall_fraction * _gauss_line(dist[near], wall_sigma_px)
    if dust_px_rc is None:
        footprint = np.zeros((rows, cols), dtype=bool)
        footprint[box] = bead > 0
        dust = _random_dust(s, rng, footprint)
    else:
        dust = np.asarray(dust_px_rc, dtype=float).reshape(-1, 4)
    for dr_, dc_, ds_, da_ in dust:
        ext = math.ceil(GAUSS_EXTENT_SIGMA * ds_) + 1
        r0, r1 = max(int(dr_) - ext, 0), min(int(dr_) + ext + 1, rows)
        c0, c1 = max(int(dc_) - ext, 0), min(int(dc_) + ext + 1, cols)
        if r0 >= r1 or c0 >= c1:
            continue
        d2 = (row_idx[r0:r1] - dr_) ** 2 + (col_idx[:, c0:c1] - dc_) ** 2
        background[r0:r1, c0:c1] += full * da_ * np.exp(-0.5 * d2 / ds_**2)

    expected = np.maximum(signal + background, 0.0)
    if not noise:
        return np.minimum(expected, full)
    gain = s.full_well_e / full  # electrons per ADU
    electrons = rng.poisson(expected * gain).astype(float)
    if s.read_noise_e > 0:
        electrons += rng.normal(0.0, s.read_noise_e, size=electrons.shape)
    counts = np.clip(np.rint(electrons / gain), 0, full)
    return counts.astype(np.uint8 if s.bit_depth == 8 else np.uint16)
