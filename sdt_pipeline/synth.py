"""Synthetic spinning-drop-tensiometer frames and recordings with known truth.

The renderer is a forward model of the camera image of a fluorescent bead (a body of revolution
about the capillary axis) seen from the side through the liquid-filled capillary:

* fluorescence intensity is proportional to the path length through the bead along the line of
  sight, ``t(z, y) = 2 sqrt(r(z)² − y²)`` for a radius profile ``r(z)``;
* the capillary is a cylindrical lens that magnifies only across the axis, by the refractive
  index ``n`` of the outer fluid: a point at true height ``y`` (from the capillary axis) is seen
  at apparent height ``y_app = n y``;
* pixels integrate the image over their area (supersampled near the bead's edge, where the
  profile has a square-root edge), then a Gaussian PSF blurs it;
* the camera adds a uniform background, an uneven glow, faint capillary-wall lines, dust specks,
  photon (Poisson) and read noise, quantises to 8 or 16 bits and saturates at full scale.

Coordinates
-----------
Images are ``(row, col)`` arrays; pixel ``(i, j)`` covers ``[i − ½, i + ½] × [j − ½, j + ½]`` in
pixel units, so its centre is at ``(i, j)``. Physical coordinates are ``z`` along the capillary
axis and ``y`` across it, in µm, measured from the point of the capillary axis that the bead's
equator sits on. For ``axis="horizontal"`` and no tilt, ``+z`` points along increasing column and
``+y`` points *up* the image (decreasing row). A tilt rotates both counter-clockwise as seen on
screen. For ``axis="vertical"`` the picture is turned by −90°: ``+z`` points down the image
(increasing row) and ``+y`` along increasing column. The pixel size is object-side along the
axis; across the axis the image is magnified by ``n`` on top of it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator
from scipy.ndimage import binary_dilation, gaussian_filter

from sdt_pipeline.errors import SDTError
from sdt_pipeline.io import atomic_write, atomic_write_bytes, atomic_write_json, atomic_write_text

__all__ = [
    "FORMATS",
    "FRAME_COLUMNS",
    "BeadShapes",
    "RenderSettings",
    "SynthBead",
    "SynthInputError",
    "bead_shapes",
    "binned_settings",
    "buoyancy_offset_um",
    "contour_volume_um3",
    "dimensionless_load",
    "experiment_toml",
    "omega_rad_s",
    "projected_thickness_um",
    "random_dust",
    "recording_name",
    "render_frame",
    "render_recording",
    "spheroid_contour_rz",
    "stretched_contour",
    "synthesize_bead",
    "write_recording",
]

# Pixels within this many pixels of one that the bead's edge crosses are integrated in strips
# (exact across the axis, `supersample` strips along it): the path length's square-root edge
# is too curved there for a low-order rule. Beyond it the interior rule below is enough.
EDGE_BAND_PX = 3.0

# Gauss–Legendre nodes per pixel side in the interior, where the path length is smooth: the
# 2 × 2 rule is exact for cubics; measured errors are ~1e-6 of the local value (tests).
INTERIOR_GAUSS_NODES = 2

# A contour's pole may sit this close to the axis (as a fraction of its largest radius) and still
# be taken as touching it; FE contours end exactly on the axis, sampled ones nearly so.
POLE_RADIUS_TOLERANCE = 0.02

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


class SynthInputError(SDTError, ValueError):
    """An invalid input to the renderer (contour, settings or recording parameters)."""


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


# --------------------------------------------------------------------------------------------
# Geometry of a body of revolution
# --------------------------------------------------------------------------------------------


def spheroid_contour_rz(r_eq: float, z_pole: float, *, n_points: int = 2001) -> NDArray:
    """Meridian contour of a spheroid, from the pole ``(0, z_pole)`` to the equator ``(r_eq, 0)``.

    Parameters
    ----------
    r_eq, z_pole : float
        Equatorial radius and polar half-length (any length unit; the contour has the same).
    n_points : int, optional
        Number of points, spaced evenly in the polar angle (dense near the pole).

    Returns
    -------
    ndarray, shape (n_points, 2)
        ``contour_rz``: columns ``r, z``.
    """
    if not (r_eq > 0 and z_pole > 0):
        raise SynthInputError(f"spheroid_contour_rz: radii must be > 0, got {r_eq}, {z_pole}")
    if n_points < 3:
        raise SynthInputError(f"spheroid_contour_rz: n_points must be >= 3, got {n_points}")
    theta = np.linspace(0.0, 0.5 * np.pi, n_points)
    r = r_eq * np.sin(theta)
    r[0] = 0.0
    z = z_pole * np.cos(theta)
    z[-1] = 0.0
    return np.column_stack([r, z])


@dataclass(frozen=True)
class _Profile:
    """``r²`` as a function of the distance ``s = |z − z_eq|`` from the equator (µm)."""

    r2: PchipInterpolator
    half_length_um: float
    r_max_um: float
    volume_um3: float

    def r2_at(self, s: NDArray) -> NDArray:
        s = np.abs(s)
        out = np.zeros_like(s, dtype=float)
        inside = s < self.half_length_um
        out[inside] = np.maximum(self.r2(s[inside]), 0.0)
        return out


def _profile(contour_rz_um: ArrayLike) -> _Profile:
    """Validate a meridian contour and build its ``r²(s)`` interpolant (monotone cubic in ``s``,
    which is smooth through the pole where ``r`` itself has a square-root behaviour)."""
    c = np.asarray(contour_rz_um, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 3:
        raise SynthInputError(f"contour_rz_um: expected an (N >= 3, 2) array, got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise SynthInputError("contour_rz_um: contains NaN or infinite values")
    r, z = c[:, 0], c[:, 1]
    if np.any(r < 0):
        raise SynthInputError("contour_rz_um: radii r must be >= 0")
    if r[0] > r[-1]:  # given from the equator to the pole: turn it round
        r, z = r[::-1], z[::-1]
    s = np.abs(z - z[-1])
    order = np.argsort(s)
    s, r = s[order], r[order]
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, r = s[keep], r[keep]
    if s.size < 3 or not np.all(np.diff(np.abs(z - z[-1])) < 0):
        raise SynthInputError(
            "contour_rz_um: z must run monotonically from the pole to the equator"
        )
    r_max = float(r.max())
    if r[-1] > POLE_RADIUS_TOLERANCE * r_max:
        raise SynthInputError(
            f"contour_rz_um: the pole end has r = {r[-1]:.4g}, off the axis (r_max = {r_max:.4g})"
        )
    r2 = r**2
    r2[-1] = 0.0
    interp = PchipInterpolator(s, r2, extrapolate=False)
    half_length = float(s[-1])
    volume = 2.0 * np.pi * float(interp.integrate(0.0, half_length))
    return _Profile(r2=interp, half_length_um=half_length, r_max_um=r_max, volume_um3=volume)


def contour_volume_um3(contour_rz_um: ArrayLike) -> float:
    """Volume of the body of revolution whose meridian (pole to equator, mirrored about the
    equator) is ``contour_rz_um``, in the cube of the contour's unit."""
    return _profile(contour_rz_um).volume_um3


def projected_thickness_um(contour_rz_um: ArrayLike, z_um: ArrayLike, y_um: ArrayLike) -> NDArray:
    """Path length ``2 sqrt(r(z)² − y²)`` through the body along the line of sight (0 outside).

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Meridian contour, columns ``r, z`` (µm), from the pole to the equator.
    z_um, y_um : array_like
        Position along the axis (from the equator) and *true* (unmagnified) height across it.

    Returns
    -------
    ndarray
        Path length in µm, broadcast over ``z_um`` and ``y_um``.
    """
    prof = _profile(contour_rz_um)
    z, y = np.broadcast_arrays(np.asarray(z_um, float), np.asarray(y_um, float))
    return 2.0 * np.sqrt(np.maximum(prof.r2_at(z.ravel()).reshape(z.shape) - y**2, 0.0))


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------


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
    module docstring; its path length is ``2 sqrt(r(z)² − (y_app/n − offset)²)``. Hence the
    sum of an ``exact`` frame times ``pixel_size²`` is ``n`` times the bead's volume.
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


# --------------------------------------------------------------------------------------------
# Shapes of a bead at a series of rotation speeds
# --------------------------------------------------------------------------------------------

SHAPE_SOURCES = ("auto", "fe", "table", "biaxial")

# Standard gravity (m/s²), for the buoyancy offset.
G_M_S2 = 9.80665


def omega_rad_s(rpm: ArrayLike) -> NDArray:
    """Angular velocity ``2 π rpm / 60`` (rad/s)."""
    return 2.0 * np.pi * np.asarray(rpm, dtype=float) / 60.0


def buoyancy_offset_um(
    rpm: ArrayLike,
    *,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    R0_um: float | None = None,
    viscosity_Pa_s: float | None = None,
) -> NDArray:
    """Vertical (camera-visible) off-axis offset of a lighter bead in a horizontal SDT (µm, true).

    Inviscid limit (Currie & Van Nieuwkoop 1982): ``δ0 = Δρ g / (ρ_fluid ω²)``, upwards. With a
    viscosity, the Stokes-sphere drag reduces the offset to ``δ0 / sqrt(1 + x²)`` and turns it
    by ``atan x`` towards the rotation, ``x = 9 μ / (2 ρ_fluid ω R0²)``; the camera sees its
    vertical component ``δ0 / (1 + x²)``.

    Parameters
    ----------
    rpm : array_like
        Rotation speeds.
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities (the fluid denser than the bead).
    R0_um : float, optional
        Bead radius at rest, needed with ``viscosity_Pa_s``.
    viscosity_Pa_s : float, optional
        Dynamic viscosity of the outer fluid; ``None`` = inviscid limit (the largest offset).

    Returns
    -------
    ndarray
        Offset in µm (positive = up, against gravity), one per rpm.
    """
    omega = omega_rad_s(rpm)
    if np.any(omega <= 0):
        raise SynthInputError(f"rpm: must be > 0, got {np.asarray(rpm).tolist()}")
    delta0 = (rho_fluid_kg_m3 - rho_bead_kg_m3) * G_M_S2 / (rho_fluid_kg_m3 * omega**2)
    if viscosity_Pa_s is not None:
        if R0_um is None or R0_um <= 0 or viscosity_Pa_s < 0:
            raise SynthInputError("buoyancy_offset_um: a viscosity needs R0_um > 0 and mu >= 0")
        x = 9.0 * viscosity_Pa_s / (2.0 * rho_fluid_kg_m3 * omega * (R0_um * 1e-6) ** 2)
        delta0 = delta0 / (1.0 + x**2)
    return delta0 * 1e6


@dataclass(frozen=True)
class BeadShapes:
    """Equilibrium contours of one bead, one per rotation speed.

    Attributes
    ----------
    rpm : tuple of float
        Rotation speeds, in the order of the contours.
    contours_rz_um : tuple of ndarray
        ``(N, 2)`` meridian contours (``r, z`` in µm, pole to equator).
    source : str
        ``"fe"`` (DOLFINx solve), ``"table"`` (the model table's stored contours), ``"biaxial"``
        (the homogeneous spheroid) or ``"explicit"`` (given by the caller).
    alpha : tuple of float or None
        Cauchy number per rpm (``None`` for explicit shapes without parameters).
    beta : float or None
        Elasto-capillary number.
    detail : dict
        How the shapes were made (mesh, law, ...), for ``truth.json``.
    """

    rpm: tuple[float, ...]
    contours_rz_um: tuple[NDArray, ...]
    source: str
    alpha: tuple[float, ...] | None = None
    beta: float | None = None
    detail: dict = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if len(self.rpm) != len(self.contours_rz_um) or not self.rpm:
            raise SynthInputError("BeadShapes: need one contour per rpm (and at least one)")
        if len(set(self.rpm)) != len(self.rpm):
            raise SynthInputError(f"BeadShapes: rpm values repeat: {list(self.rpm)}")
        for rpm, contour in zip(self.rpm, self.contours_rz_um, strict=True):
            if not rpm > 0:
                raise SynthInputError(f"BeadShapes: rpm must be > 0, got {rpm}")
            _profile(contour)
        if self.detail is None:
            object.__setattr__(self, "detail", {})

    @property
    def aspect_ratio(self) -> NDArray:
        """True ``d = d_max / d_min`` of each contour."""
        return np.array([_aspect_ratio(c) for c in self.contours_rz_um])


def _aspect_ratio(contour_rz: ArrayLike) -> float:
    prof = _profile(contour_rz)
    return prof.half_length_um / prof.r_max_um


def dimensionless_load(
    rpm: ArrayLike,
    *,
    G0_Pa: float,
    Gamma_N_m: float,
    R0_um: float,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
) -> tuple[NDArray, float]:
    """``alpha = Δρ R0² ω² / G0`` per rpm and ``beta = Γ / (G0 R0)``."""
    checks = {
        "G0_Pa": G0_Pa,
        "R0_um": R0_um,
        "rho_bead_kg_m3": rho_bead_kg_m3,
        "rho_fluid_kg_m3": rho_fluid_kg_m3,
    }
    for key, value in checks.items():
        if not (value is not None and math.isfinite(value) and value > 0):
            raise SynthInputError(f"{key}: must be a positive number, got {value!r}")
    if not (Gamma_N_m is not None and math.isfinite(Gamma_N_m) and Gamma_N_m >= 0):
        raise SynthInputError(f"Gamma_N_m: must be a number >= 0, got {Gamma_N_m!r}")
    if rho_fluid_kg_m3 <= rho_bead_kg_m3:
        raise SynthInputError(
            f"rho_fluid_kg_m3 = {rho_fluid_kg_m3} must exceed rho_bead_kg_m3 = {rho_bead_kg_m3} "
            "(the outer fluid must be denser to centre the bead)"
        )
    r0_m = R0_um * 1e-6
    alpha = (rho_fluid_kg_m3 - rho_bead_kg_m3) * r0_m**2 * omega_rad_s(rpm) ** 2 / G0_Pa
    return alpha, Gamma_N_m / (G0_Pa * r0_m)


def bead_shapes(
    rpm: ArrayLike,
    *,
    G0_Pa: float,
    Gamma_N_m: float,
    R0_um: float,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    source: str = "auto",
    mesh: str | int = "default",
) -> BeadShapes:
    """Equilibrium contours of a bead at each rpm from the forward model.

    Parameters
    ----------
    rpm : array_like
        Rotation speeds (> 0).
    G0_Pa, Gamma_N_m, R0_um, rho_bead_kg_m3, rho_fluid_kg_m3 : float
        The bead and the fluid.
    source : {"auto", "fe", "table", "biaxial"}, optional
        ``"fe"``: DOLFINx continuation (:func:`solver.sweep`); ``"table"``: the shipped model
        table's interpolated contours; ``"biaxial"``: the homogeneous spheroid. ``"auto"`` takes
        the first available in that order.
    mesh : str or int, optional
        FE mesh (for ``"fe"``).

    Returns
    -------
    BeadShapes
        Contours in µm (the solver's R0 = 1 units times ``R0_um``).
    """
    if source not in SHAPE_SOURCES:
        raise SynthInputError(f"source: expected one of {SHAPE_SOURCES}, got {source!r}")
    rpm_arr = np.asarray(rpm, dtype=float).ravel()
    if rpm_arr.size == 0 or not np.all(np.isfinite(rpm_arr)) or np.any(rpm_arr <= 0):
        raise SynthInputError(f"rpm: expected positive numbers, got {rpm_arr.tolist()}")
    alpha, beta = dimensionless_load(
        rpm_arr,
        G0_Pa=G0_Pa,
        Gamma_N_m=Gamma_N_m,
        R0_um=R0_um,
        rho_bead_kg_m3=rho_bead_kg_m3,
        rho_fluid_kg_m3=rho_fluid_kg_m3,
    )
    import solver

    chosen = source
    if source == "auto":
        chosen = "fe" if solver.fem_available() else ("table" if _table_available() else "biaxial")
    detail: dict = {}
    if chosen == "fe":
        try:
            states = solver.sweep(beta, alpha, mesh=mesh)
        except solver.SolverConvergenceError as exc:
            raise SynthInputError(
                f"FE shapes for beta = {beta:.4g}, alpha up to {alpha.max():.4g}: {exc}"
            ) from exc
        contours = [s.contour_rz for s in states]
        detail = {"mesh": states[0].mesh, "law": states[0].law, "function": "solver.sweep"}
    elif chosen == "table":
        table = solver.load_table()
        try:
            contours = [table.contour(a, beta) for a in alpha]
        except solver.TableRangeError as exc:
            raise SynthInputError(f"model-table shapes: {exc}") from exc
        detail = {"function": "solver.load_table().contour", "provenance": table.provenance}
    else:
        states = [solver.biaxial_state(a, beta) for a in alpha]
        contours = [s.contour_rz for s in states]
        detail = {"function": "solver.biaxial_state"}
    return BeadShapes(
        rpm=tuple(float(r) for r in rpm_arr),
        contours_rz_um=tuple(np.asarray(c, dtype=float) * R0_um for c in contours),
        source=chosen,
        alpha=tuple(float(a) for a in alpha),
        beta=float(beta),
        detail=detail,
    )


def _table_available() -> bool:
    import solver

    try:
        solver.load_table()
    except (OSError, ValueError, AttributeError):
        return False
    return True


def stretched_contour(contour_rz_um: ArrayLike, aspect_ratio: float) -> NDArray:
    """The contour stretched along its axis (volume kept) to the aspect ratio ``aspect_ratio``.

    ``z → λ z``, ``r → r / sqrt(λ)`` multiplies ``d`` by ``λ^{3/2}``; used for the transient
    frames at the start of a recording, where the bead is still elongating.
    """
    c = np.asarray(contour_rz_um, dtype=float)
    lam = (aspect_ratio / _aspect_ratio(c)) ** (2.0 / 3.0)
    return np.column_stack([c[:, 0] / math.sqrt(lam), c[:, 1] * lam])


# --------------------------------------------------------------------------------------------
# Recordings
# --------------------------------------------------------------------------------------------

# Each transient frame closes this fraction of the remaining gap to the steady shape: the
# relaxation after a change of speed, sampled at about one frame per half-life.
TRANSIENT_DECAY = 0.5

FRAME_COLUMNS = (
    "frame",
    "transient",
    "aspect_ratio",
    "d_max_um",
    "d_min_um",
    "centre_row_px",
    "centre_col_px",
    "offset_um",
    "offset_apparent_um",
)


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


def _footprint(
    contours: list[NDArray],
    centres: list[NDArray],
    offsets: list[float],
    *,
    settings: RenderSettings,
    tilt_deg: float,
) -> NDArray:
    """Union of the frames' bead masks (where the exact path length is > 0)."""
    mask = np.zeros(settings.frame_shape, dtype=bool)
    for contour, centre, offset in zip(contours, centres, offsets, strict=True):
        img = render_frame(
            contour,
            settings=settings,
            centre_px_rc=tuple(centre),
            tilt_deg=tilt_deg,
            offset_um=offset,
            exact=True,
        )
        mask |= img > 0
    return mask


def _touches_border(mask: NDArray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def render_recording(
    contour_rz_um: ArrayLike,
    *,
    rng: np.random.Generator,
    settings: RenderSettings | None = None,
    n_frames: int = 6,
    n_transient: int = 2,
    start_aspect_ratio: float = 1.0,
    centre_px_rc: tuple[float, float] | None = None,
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    transient_offset_um: float = 20.0,
    jitter_px: float = 0.3,
    dust_px_rc: ArrayLike | None = None,
    allow_clipping: bool = False,
) -> tuple[NDArray, pd.DataFrame]:
    """Render the frames of one recording at one rotation speed.

    The first ``n_transient`` frames show the bead still settling: its aspect ratio relaxes from
    ``start_aspect_ratio`` towards the steady one (each frame closing ``TRANSIENT_DECAY`` of the
    gap, volume kept, see :func:`stretched_contour`) and it sits ``transient_offset_um`` (times
    the same decay) further off the axis. Every frame's centre jitters by a Gaussian of
    ``jitter_px`` in row and column. Dust is the same in every frame.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Steady meridian contour (µm, ``r, z``, pole to equator).
    rng : numpy.random.Generator
        Source of all randomness.
    settings : RenderSettings, optional
        Optics and camera (default ``RenderSettings()``).
    n_frames, n_transient : int, optional
        Frames in the recording, of which the first ``n_transient`` are transient.
    start_aspect_ratio : float, optional
        Aspect ratio the transient starts from (the previous speed's, 1 from rest).
    centre_px_rc : (float, float), optional
        Mean ``(row, col)`` of the image of the axis point at the bead's equator (default the
        frame centre).
    tilt_deg : float, optional
        Tilt of the axis (see :func:`render_frame`).
    offset_um : float, optional
        Steady true offset of the bead from the axis (e.g. :func:`buoyancy_offset_um`).
    transient_offset_um : float, optional
        Extra offset of the transient frames before decay.
    jitter_px : float, optional
        Standard deviation of the centre's frame-to-frame jitter (px).
    dust_px_rc : (K, 4) array_like, optional
        Dust specks (see :func:`render_frame`); default :func:`random_dust` away from the bead.
    allow_clipping : bool, optional
        Allow the bead to touch the frame's border (otherwise :class:`SynthInputError`).

    Returns
    -------
    frames : ndarray, shape (n_frames, rows, cols)
        ``uint8``/``uint16`` frames, each ``(row, col)``.
    truth : pandas.DataFrame
        One row per frame, columns ``FRAME_COLUMNS`` (true geometry of each frame).
    """
    s = settings if settings is not None else RenderSettings()
    if not (int(n_frames) == n_frames and n_frames >= 1):
        raise SynthInputError(f"n_frames: must be an int >= 1, got {n_frames!r}")
    if not (int(n_transient) == n_transient and 0 <= n_transient < n_frames):
        raise SynthInputError(f"n_transient: must be an int in [0, n_frames), got {n_transient!r}")
    if not start_aspect_ratio >= 1.0:
        raise SynthInputError(f"start_aspect_ratio: must be >= 1, got {start_aspect_ratio!r}")
    if not jitter_px >= 0:
        raise SynthInputError(f"jitter_px: must be >= 0, got {jitter_px!r}")
    steady = np.asarray(contour_rz_um, dtype=float)
    d_steady = _aspect_ratio(steady)
    rows, cols = s.frame_shape
    base = (
        np.array([(rows - 1) / 2.0, (cols - 1) / 2.0])
        if centre_px_rc is None
        else np.asarray(centre_px_rc, dtype=float)
    )
    contours, centres, offsets, records = [], [], [], []
    for i in range(n_frames):
        transient = i < n_transient
        if transient:
            remaining = TRANSIENT_DECAY ** (i + 1)
            d = d_steady + (start_aspect_ratio - d_steady) * remaining
            contour = stretched_contour(steady, d)
            offset = offset_um + transient_offset_um * remaining
        else:
            contour, offset = steady, offset_um
        centre = base + rng.normal(0.0, jitter_px, size=2) if jitter_px > 0 else base.copy()
        prof = _profile(contour)
        contours.append(contour)
        centres.append(centre)
        offsets.append(offset)
        records.append(
            {
                "frame": i,
                "transient": transient,
                "aspect_ratio": prof.half_length_um / prof.r_max_um,
                "d_max_um": 2.0 * prof.half_length_um,
                "d_min_um": 2.0 * prof.r_max_um,
                "centre_row_px": centre[0],
                "centre_col_px": centre[1],
                "offset_um": offset,
                "offset_apparent_um": s.refractive_index * offset,
            }
        )
    footprint = _footprint(contours, centres, offsets, settings=s, tilt_deg=tilt_deg)
    if not allow_clipping and _touches_border(footprint):
        raise SynthInputError(
            f"the bead (d = {d_steady:.3g}, length {records[-1]['d_max_um']:.0f} µm) does not fit "
            f"in the {rows} x {cols} px frame at {s.pixel_size_um} µm/px; use a larger frame, "
            "smaller pixels or allow_clipping"
        )
    dust = (
        random_dust(s, rng, avoid_mask=footprint)
        if dust_px_rc is None
        else np.asarray(dust_px_rc, dtype=float).reshape(-1, 4)
    )
    frames = np.stack(
        [
            render_frame(
                contour,
                settings=s,
                centre_px_rc=tuple(centre),
                tilt_deg=tilt_deg,
                offset_um=offset,
                dust_px_rc=dust,
                rng=rng,
            )
            for contour, centre, offset in zip(contours, centres, offsets, strict=True)
        ]
    )
    return frames, pd.DataFrame.from_records(records, columns=list(FRAME_COLUMNS))


# --------------------------------------------------------------------------------------------
# Files: recordings, experiment.toml, truth.json
# --------------------------------------------------------------------------------------------

FORMATS = ("png", "tiff", "avi")
TRUTH_NAME = "truth.json"
EXPERIMENT_NAME = "experiment.toml"
# A lossless AVI codec that OpenCV's FFmpeg writes and reads back bit for bit (8-bit grey,
# even frame sizes); other codecs (MJPG, ...) would bias sub-pixel edges.
AVI_FOURCC = "FFV1"
AVI_FPS = 10.0


def binned_settings(settings: RenderSettings, binning: int) -> RenderSettings:
    """Settings of a camera read out with ``binning × binning`` pixels summed into one.

    The pixel size grows and the frame shrinks by ``binning``; the summed pixel collects
    ``binning²`` times the electrons and ``binning`` times the read noise, scaled back to the
    same bit depth (so the photon noise in ADU falls by ``binning``). Optical lengths (PSF, wall
    width) are object-side and unchanged.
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


def recording_name(bead: str, rpm: float) -> str:
    """File/folder stem of a recording, ``<bead>_<rpm>rpm`` (the rpm readable from the name)."""
    return f"{bead}_{rpm:g}rpm"


def write_recording(stem: Path, frames: NDArray, *, fmt: str) -> Path:
    """Write ``frames`` ((n, rows, cols) uint8/uint16) losslessly as one recording.

    Parameters
    ----------
    stem : Path
        Path without extension: ``stem/frame_0001.png``... (``"png"``), ``stem.tif``
        (``"tiff"``: multi-page, deflate with a horizontal predictor) or ``stem.avi``
        (``"avi"``: FFV1, 8-bit, even frame sizes only).
    frames : ndarray
        The frames, ``(row, col)`` each.
    fmt : {"png", "tiff", "avi"}
        Format.

    Returns
    -------
    Path
        The recording's file or folder.
    """
    import cv2
    import tifffile

    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")
    frames = np.asarray(frames)
    if frames.ndim != 3 or frames.dtype not in (np.uint8, np.uint16):
        raise SynthInputError("frames: expected an (n, rows, cols) uint8 or uint16 array")
    if fmt == "png":
        # on noisy frames the "sub" filter at level 6 compresses best (30 % smaller than the
        # adaptive default) and ~20 times faster than level 9, which LZ77 matching cannot help
        png_params = [
            cv2.IMWRITE_PNG_FILTER,
            cv2.IMWRITE_PNG_FILTER_SUB,
            cv2.IMWRITE_PNG_COMPRESSION,
            6,
        ]
        folder = Path(stem)
        folder.mkdir(parents=True, exist_ok=True)
        for i, frame in enumerate(frames, start=1):
            ok, buf = cv2.imencode(".png", frame, png_params)
            if not ok:
                raise SynthInputError(f"{folder}: OpenCV could not encode frame {i} as PNG")
            atomic_write_bytes(folder / f"frame_{i:04d}.png", buf.tobytes())
        return folder
    if fmt == "tiff":
        path = Path(stem).with_name(Path(stem).name + ".tif")
        atomic_write(
            path,
            lambda p: tifffile.imwrite(
                p, frames, compression="zlib", predictor=True, photometric="minisblack"
            ),
        )
        return path
    path = Path(stem).with_name(Path(stem).name + ".avi")
    rows, cols = frames.shape[1:]
    if frames.dtype != np.uint8 or rows % 2 or cols % 2:
        raise SynthInputError(
            f"{path}: AVI ({AVI_FOURCC}) needs 8-bit frames of even size, got "
            f"{frames.dtype} {rows} x {cols}; use png or tiff"
        )

    def write_avi(tmp: Path) -> None:
        video = tmp.with_name(tmp.name + ".avi")  # OpenCV picks the container by extension
        try:
            writer = cv2.VideoWriter(
                str(video),
                cv2.CAP_FFMPEG,
                cv2.VideoWriter_fourcc(*AVI_FOURCC),
                AVI_FPS,
                (cols, rows),
                False,
            )
            if not writer.isOpened():
                raise SynthInputError(f"{path}: this OpenCV cannot write {AVI_FOURCC} AVI")
            for frame in frames:
                writer.write(frame)
            writer.release()
            _check_lossless(video, frames)
            video.replace(tmp)
        finally:
            video.unlink(missing_ok=True)

    atomic_write(path, write_avi)
    return path


def _check_lossless(video: Path, frames: NDArray) -> None:
    """Decode ``video`` and require it to equal ``frames`` exactly."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    try:
        for i, frame in enumerate(frames):
            ok, got = cap.read()
            if not ok:
                raise SynthInputError(f"{video}: frame {i + 1} cannot be read back")
            if got.ndim == 3:
                got = got[:, :, 0]
            if not np.array_equal(got, frame):
                raise SynthInputError(f"{video}: the codec altered frame {i + 1}; use png/tiff")
    finally:
        cap.release()


def experiment_toml(
    *,
    settings: RenderSettings,
    rho_bead_kg_m3: float,
    rho_fluid_kg_m3: float,
    videos: dict[str, float],
    R0_um: float | None = None,
    R0_err_um: float | None = None,
) -> str:
    """Text of an ``experiment.toml`` (the README's format) describing synthetic recordings."""
    lines = [
        "# Synthetic recordings made by sdt-synth (sdt-pipeline); the truth is in truth.json.",
        "[optics]",
        f"pixel_size_um = {settings.pixel_size_um!r}",
        f"refractive_index = {settings.refractive_index!r}",
        f'axis = "{settings.axis}"',
        "",
        "[sample]",
        f"rho_bead_kg_m3 = {float(rho_bead_kg_m3)!r}",
        f"rho_fluid_kg_m3 = {float(rho_fluid_kg_m3)!r}",
    ]
    if R0_um is not None:
        lines.append(f"R0_um = {float(R0_um)!r}")
    if R0_err_um is not None:
        lines.append(f"R0_err_um = {float(R0_err_um)!r}")
    lines += [f"capillary_diameter_mm = {settings.capillary_diameter_um / 1000.0!r}", ""]
    lines.append("[videos]")
    lines += [f'"{name}" = {float(rpm):g}' for name, rpm in videos.items()]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class SynthBead:
    """What :func:`synthesize_bead` wrote.

    Attributes
    ----------
    bead_dir : Path
        The bead's folder (recordings, ``experiment.toml``, ``truth.json``).
    truth : dict
        The content of ``truth.json``.
    frames : pandas.DataFrame
        One row per frame of every recording: ``recording, rpm`` and ``FRAME_COLUMNS``.
    """

    bead_dir: Path
    truth: dict
    frames: pd.DataFrame


def synthesize_bead(
    out_dir: str | Path,
    *,
    rpm: ArrayLike | None = None,
    G0_Pa: float | None = None,
    Gamma_N_m: float | None = None,
    R0_um: float | None = None,
    rho_bead_kg_m3: float = 997.0,
    rho_fluid_kg_m3: float = 1900.0,
    shapes: BeadShapes | None = None,
    source: str = "auto",
    mesh: str | int = "default",
    name: str = "B1",
    settings: RenderSettings | None = None,
    binning: int = 1,
    n_frames: int = 6,
    n_transient: int = 2,
    fmt: str = "png",
    seed: int = 0,
    tilt_deg: float = 0.0,
    jitter_px: float = 0.3,
    transient_offset_um: float = 20.0,
    viscosity_Pa_s: float | None = None,
    write_R0: bool = True,
    R0_err_um: float | None = None,
    allow_clipping: bool = False,
) -> SynthBead:
    """Render one bead's recordings (one per rpm) with ``experiment.toml`` and ``truth.json``.

    The shapes come from the forward model for ``(G0_Pa, Gamma_N_m, R0_um, rho_bead_kg_m3,
    rho_fluid_kg_m3, rpm)`` (see :func:`bead_shapes`) or are given as ``shapes``. Speeds are
    rendered in increasing order, each recording's transient starting from the previous speed's
    shape (the first from rest). The steady offset is the inviscid (or viscous) buoyancy offset
    (:func:`buoyancy_offset_um`). Everything random derives from ``seed``: with
    ``children = numpy.random.SeedSequence(seed).spawn(n_rpm + 1)``, ``children[0]`` draws the
    bead's sub-pixel centre and ``children[k + 1]`` the ``k``-th speed's recording (in increasing
    rpm) through :func:`render_recording`, so each recording can be re-rendered alone from
    ``truth.json``.

    Parameters
    ----------
    out_dir : str or Path
        The ``video_dir``; the bead's files go to ``out_dir/name/``.
    rpm : array_like, optional
        Rotation speeds (required unless ``shapes`` is given).
    G0_Pa, Gamma_N_m, R0_um : float, optional
        Shear modulus, interfacial energy and rest radius (required unless ``shapes``).
    rho_bead_kg_m3, rho_fluid_kg_m3 : float, optional
        Densities (default water in Fomblin Y).
    shapes : BeadShapes, optional
        Explicit shapes; ``R0_um`` is then taken from their volume unless given.
    source, mesh : optional
        Shape source and FE mesh for :func:`bead_shapes`.
    name : str, optional
        Bead name (folder and recording prefix).
    settings : RenderSettings, optional
        Camera and optics before binning (default the paper's set-up).
    binning : int, optional
        Camera binning (see :func:`binned_settings`).
    n_frames, n_transient : int, optional
        Frames per recording and how many of them are transient.
    fmt : {"png", "tiff", "avi"}, optional
        Recording format (see :func:`write_recording`).
    seed : int, optional
        Seed of ``numpy.random.SeedSequence``.
    tilt_deg : float, optional
        Tilt of the capillary axis in the image.
    jitter_px, transient_offset_um : float, optional
        See :func:`render_recording`.
    viscosity_Pa_s : float, optional
        Outer fluid's viscosity for the buoyancy offset (``None``: inviscid limit).
    write_R0 : bool, optional
        Write ``R0_um`` (and ``R0_err_um``) into ``experiment.toml`` as if measured at rest;
        otherwise the analysis must measure it from the bead's volume.
    R0_err_um : float, optional
        Uncertainty written with ``R0_um``.
    allow_clipping : bool, optional
        Allow the bead to leave the frame.

    Returns
    -------
    SynthBead
    """
    if not name or any(ch in name for ch in '/\\"') or name.startswith("."):
        raise SynthInputError(f"name: {name!r} is not a usable folder name")
    base_settings = settings if settings is not None else RenderSettings()
    s = binned_settings(base_settings, binning)
    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")
    if shapes is None:
        if rpm is None or G0_Pa is None or Gamma_N_m is None or R0_um is None:
            raise SynthInputError(
                "synthesize_bead: give rpm, G0_Pa, Gamma_N_m and R0_um, or shapes"
            )
        shapes = bead_shapes(
            rpm,
            G0_Pa=G0_Pa,
            Gamma_N_m=Gamma_N_m,
            R0_um=R0_um,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
            source=source,
            mesh=mesh,
        )
    elif rpm is not None and tuple(np.asarray(rpm, float).ravel()) != shapes.rpm:
        raise SynthInputError("synthesize_bead: rpm disagrees with shapes.rpm")
    volumes = np.array([contour_volume_um3(c) for c in shapes.contours_rz_um])
    r0_volume_um = float((3.0 * volumes.mean() / (4.0 * np.pi)) ** (1.0 / 3.0))
    r0 = float(R0_um) if R0_um is not None else r0_volume_um
    if G0_Pa is not None and Gamma_N_m is not None:
        alpha, beta = dimensionless_load(
            shapes.rpm,
            G0_Pa=G0_Pa,
            Gamma_N_m=Gamma_N_m,
            R0_um=r0,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
        )
    else:
        alpha = np.array(shapes.alpha) if shapes.alpha is not None else None
        beta = shapes.beta
    offsets = buoyancy_offset_um(
        shapes.rpm,
        rho_bead_kg_m3=rho_bead_kg_m3,
        rho_fluid_kg_m3=rho_fluid_kg_m3,
        R0_um=r0,
        viscosity_Pa_s=viscosity_Pa_s,
    )
    bead_dir = Path(out_dir) / name
    bead_dir.mkdir(parents=True, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(len(shapes.rpm) + 1)
    bead_rng = np.random.default_rng(seeds[0])
    rows, cols = s.frame_shape
    centre = np.array([(rows - 1) / 2.0, (cols - 1) / 2.0]) + bead_rng.uniform(-0.5, 0.5, 2)

    order = np.argsort(shapes.rpm, kind="stable")
    previous_d = 1.0
    videos: dict[str, float] = {}
    recordings: list[dict] = []
    tables = []
    for k in order:
        rpm_k = shapes.rpm[k]
        contour = shapes.contours_rz_um[k]
        frames, table = render_recording(
            contour,
            rng=np.random.default_rng(seeds[k + 1]),
            settings=s,
            n_frames=n_frames,
            n_transient=n_transient,
            start_aspect_ratio=previous_d,
            centre_px_rc=tuple(centre),
            tilt_deg=tilt_deg,
            offset_um=float(offsets[k]),
            transient_offset_um=transient_offset_um,
            jitter_px=jitter_px,
            allow_clipping=allow_clipping,
        )
        stem = recording_name(name, rpm_k)
        path = write_recording(bead_dir / stem, frames, fmt=fmt)
        videos[path.name] = rpm_k
        prof = _profile(contour)
        recordings.append(
            {
                "name": stem,
                "path": path.name,
                "rpm": rpm_k,
                "omega_rad_s": float(omega_rad_s(rpm_k)),
                "alpha": None if alpha is None else float(alpha[k]),
                "aspect_ratio": prof.half_length_um / prof.r_max_um,
                "d_max_um": 2.0 * prof.half_length_um,
                "d_min_um": 2.0 * prof.r_max_um,
                "volume_um3": prof.volume_um3,
                "offset_um": float(offsets[k]),
                "offset_apparent_um": s.refractive_index * float(offsets[k]),
                "n_frames": int(n_frames),
                "n_transient": int(n_transient),
                "frames": table.to_dict(orient="records"),
                "contour_rz_um": np.asarray(contour).tolist(),
            }
        )
        tables.append(table.assign(recording=stem, rpm=rpm_k))
        previous_d = _aspect_ratio(contour)

    truth = {
        "synthetic": True,
        "generator": f"sdt_pipeline.synth (sdt-pipeline {_version()})",
        "bead": name,
        "G0_Pa": G0_Pa,
        "Gamma_N_m": Gamma_N_m,
        "Gamma_mN_m": None if Gamma_N_m is None else 1e3 * Gamma_N_m,
        "R0_um": r0,
        "R0_from_volume_um": r0_volume_um,
        "rho_bead_kg_m3": float(rho_bead_kg_m3),
        "rho_fluid_kg_m3": float(rho_fluid_kg_m3),
        "delta_rho_kg_m3": float(rho_fluid_kg_m3 - rho_bead_kg_m3),
        "beta": None if beta is None else float(beta),
        "rpm": [float(r) for r in sorted(shapes.rpm)],
        "aspect_ratio": [float(shapes.aspect_ratio[i]) for i in order],
        "alpha": None if alpha is None else [float(alpha[i]) for i in order],
        "shape_source": shapes.source,
        "shape_detail": shapes.detail,
        "seed": int(seed),
        "format": fmt,
        "binning": int(binning),
        "settings": s.to_dict(),
        "settings_before_binning": base_settings.to_dict(),
        "tilt_deg": float(tilt_deg),
        "centre_px_rc": centre.tolist(),
        "jitter_px": float(jitter_px),
        "transient_offset_um": float(transient_offset_um),
        "transient_decay": TRANSIENT_DECAY,
        "viscosity_Pa_s": viscosity_Pa_s,
        "R0_written": bool(write_R0),
        "R0_err_um": R0_err_um if write_R0 else None,
        "recordings": recordings,
    }
    atomic_write_text(
        bead_dir / EXPERIMENT_NAME,
        experiment_toml(
            settings=s,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
            videos=videos,
            R0_um=r0 if write_R0 else None,
            R0_err_um=R0_err_um if write_R0 else None,
        ),
    )
    atomic_write_json(bead_dir / TRUTH_NAME, truth)
    frames_df = pd.concat(tables, ignore_index=True)
    return SynthBead(bead_dir=bead_dir, truth=truth, frames=frames_df)


def _version() -> str:
    from sdt_pipeline import __version__

    return __version__
