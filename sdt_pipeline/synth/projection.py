"""The bead's image before the camera: the pixel-averaged path length through the bead.

The optics and the ``(row, col)`` / ``(z, y)`` conventions are described in the package
docstring (:mod:`sdt_pipeline.synth`): a pixel's ``z`` and apparent height ``y_app`` are its
offset from the centre along ``e_z`` and ``e_y``; the path length there is
``2 sqrt(r(z)² − (y_app/n − offset)²)``, averaged over the pixel's area.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from sdt_pipeline.synth.geometry import ContourProfile

# Pixels within this many pixels of one that the bead's edge crosses are integrated in strips
# (exact across the axis, `supersample` strips along it): the path length's square-root edge
# is too curved there for a low-order rule. Beyond it the interior rule below is enough.
EDGE_BAND_PX = 3.0


# Gauss–Legendre nodes per pixel side in the interior, where the path length is smooth: the
# 2 × 2 rule is exact for cubics; measured errors are ~1e-6 of the local value (tests).
INTERIOR_GAUSS_NODES = 2


def tilted_axis_vectors(axis: str, tilt_deg: float) -> tuple[NDArray, NDArray]:
    """Unit vectors ``e_z`` and ``e_y`` in (row, col) pixel components of a ``"horizontal"`` or
    ``"vertical"`` capillary axis turned by ``tilt_deg`` (the renderer's convention)."""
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
    prof: ContourProfile,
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
    prof: ContourProfile,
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


def bead_thickness_image(
    prof: ContourProfile,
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
