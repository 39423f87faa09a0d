"""One frame of a liquid drop measured: its shape, Γ from the Young–Laplace fit, the flags.

The interface (the per-rpm, per-drop and time-series code calls it frame by frame)::

    measure_drop_frame(image, *, optics, imaging, omega_rad_s, delta_rho_kg_m3, walls=None,
                       find_axis=True, capillary_diameter_mm=None) -> dict
    drop_frame_edges(image, *, optics, imaging, ...same...) -> (N, 2) edge points (row, col) px
    drop_contour_px_rc(row, *, optics) -> (M, 2) the fitted Young–Laplace contour (row, col) px

:func:`measure_drop_frame` returns one row with the keys of :data:`DROP_FRAME_COLUMNS` (no
identification: the recording adds ``recording, rpm, omega_rad_s, frame, time_s``...):

- ``imaging`` (as declared) and ``imaging_detected`` (``"fluorescence"``, ``"brightfield"`` or
  ``""`` when no object stands out: :func:`~sdt_pipeline.image.polarity.detect_polarity`);
- the model-free shape, as for beads (:func:`~sdt_pipeline.image.bead_shape` on the edge
  points): ``d_max_um`` (L), ``d_min_um`` (true D: apparent width divided by ``n``),
  ``d_min_apparent_um``, ``aspect_ratio`` (L/D), ``volume_um3``, ``R0_um`` (volume-equivalent
  radius); ``centroid_row_px``, ``centroid_col_px``, ``axis_angle_deg`` (the Young–Laplace
  fit's centre and axis when it converged, else the shape's), ``offset_um`` (from the walls);
- image quality: ``saturation_fraction`` (of the edge profiles' samples; backlit: of those
  beyond the edge, the background's, since a saturated core is harmless), ``contrast`` (a
  bright object: peak / (peak + background); a silhouette: rim depth / background, at full
  resolution: :mod:`~sdt_pipeline.drop.contrast`), ``snr``,
  ``edge_sigma_px``, ``n_edge_points``; the capillary axis ``wall_row_px, wall_col_px,
  wall_angle_deg, wall_separation_px`` and the lines seen ``wall_lines_separation_px`` (as
  for beads: :func:`~sdt_pipeline.measure.frame.frame_wall_options` applies to these rows);
- Γ: ``Gamma_mN_m`` and ``Gamma_err_mN_m`` (by ``method``; the total of
  ``Gamma_stat_err_mN_m``, the fit's, and ``Gamma_edge_err_mN_m``, the edge's systematic part:
  :mod:`~sdt_pipeline.drop.edge_error`), ``Gamma_vonnegut_mN_m`` (raw
  Vonnegut ``Δρ ω² (D/2)³ / 4``), ``Gamma_vonnegut_corrected_mN_m`` (times ``f(L/D)``, from
  the measured L and D); the fit: ``yl_alpha``, ``yl_lambda``, ``yl_b_um`` (apex radius),
  ``yl_aspect_ratio``, ``yl_rms_px`` (rms residual, image px); ``method`` and ``note``;
- ``usable``, one boolean column per flag word of :data:`sdt_pipeline.flags.FRAME_FLAGS` then
  :data:`~sdt_pipeline.flags.DROP_FRAME_FLAGS` (``touches_wall``, ``imaging_mismatch``), and
  ``flags`` (joined).

**Γ per frame**: :mod:`~sdt_pipeline.drop.frame_gamma` (the Young–Laplace fit, the
corrected Vonnegut fallback, Γ's error with its statistical and edge parts).

Positions are in frame pixels; with ``optics.roi_px`` only that box of the frame is analysed
(as for beads).

**Frames not used** (``usable`` false; every Γ column NaN, so that no wrong number is silent):
no object found, the drop leaves the field (``clipped``), touches a capillary wall
(``touches_wall``: its edge within :data:`WALL_CONTACT_PX` of a wall line, or its silhouette
merging with one), too few edge points (``no_edge``), mostly saturated profiles, or a frame
whose polarity contradicts ``imaging`` (``imaging_mismatch``: a dark-rimmed silhouette on a
bright background declared ``"fluorescence"``, or the reverse; nothing is measured then).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sdt_pipeline import flags
from sdt_pipeline.config import Optics
from sdt_pipeline.drop.contrast import rim_quality
from sdt_pipeline.drop.frame_gamma import (
    VONNEGUT_ASPECT_RATIO,
    fit_frame,
    gamma_columns,
)
from sdt_pipeline.drop.refine import refine_projection, start_angle
from sdt_pipeline.drop.young_laplace import (
    YoungLaplaceFit,
    drop_contour_px_rc,
)
from sdt_pipeline.image import (
    EdgeFit,
    Segmentation,
    WallAxis,
    axis_vectors,
    bead_shape,
    find_walls,
    fit_edges,
    segment_bead,
)
from sdt_pipeline.image.backlit_objects import near_others
from sdt_pipeline.image.backlit_rim import linearised
from sdt_pipeline.image.brightfield import fit_step_edges, segment_silhouette
from sdt_pipeline.image.polarity import CoarseResidual, coarse_residual, detect_polarity
from sdt_pipeline.image.segment import box_ceiling, sensor_ceiling
from sdt_pipeline.image.shape import BeadShape
from sdt_pipeline.measure.frame import (
    LOW_SNR,
    MIN_EDGE_POINTS,
    SATURATED_FLAG_FRACTION,
    SATURATED_UNUSABLE_FRACTION,
    axis_offset_um,
    roi_view,
    row_to_frame,
    shape_columns,
    walls_moved,
)

__all__ = [
    "DROP_FLAG_COLUMNS",
    "DROP_FRAME_COLUMNS",
    "IMAGING_CHOICES",
    "VONNEGUT_ASPECT_RATIO",
    "WALL_CONTACT_PX",
    "drop_contour_px_rc",
    "drop_frame_edges",
    "measure_drop_frame",
]

#: The two imaging modes and the polarity each expects (see the module docstring).
IMAGING_CHOICES = ("fluorescence", "brightfield")
_POLARITY = {"fluorescence": "bright", "brightfield": "dark"}
_IMAGING_OF = {"bright": "fluorescence", "dark": "brightfield"}
_LOOKS = {
    "bright": "a bright object on a dark background",
    "dark": "a dark silhouette on a bright background",
}
#: An edge point this close (image px) to a wall line's centre means the drop touches the wall.
WALL_CONTACT_PX = 5.0

#: The flag columns of a drop's frame row, in order.
DROP_FLAG_COLUMNS = (*flags.FRAME_FLAGS, *flags.DROP_FRAME_FLAGS)
#: Keys of :func:`measure_drop_frame`'s row, in order.
DROP_FRAME_COLUMNS = [
    "imaging",
    "imaging_detected",
    "d_max_um",
    "d_min_um",
    "d_min_apparent_um",
    "aspect_ratio",
    "R0_um",
    "volume_um3",
    "centroid_row_px",
    "centroid_col_px",
    "axis_angle_deg",
    "offset_um",
    "saturation_fraction",
    "contrast",
    "snr",
    "edge_sigma_px",
    "n_edge_points",
    "wall_row_px",
    "wall_col_px",
    "wall_angle_deg",
    "wall_separation_px",
    "wall_lines_separation_px",
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "Gamma_stat_err_mN_m",
    "Gamma_edge_err_mN_m",
    "Gamma_vonnegut_mN_m",
    "Gamma_vonnegut_corrected_mN_m",
    "yl_alpha",
    "yl_lambda",
    "yl_b_um",
    "yl_aspect_ratio",
    "yl_rms_px",
    "method",
    "note",
    "usable",
    *DROP_FLAG_COLUMNS,
    "flags",
]
_NUMERIC = [
    c for c in DROP_FRAME_COLUMNS[2 : DROP_FRAME_COLUMNS.index("method")] if c != "n_edge_points"
]


@dataclass
class _DropEdges:
    """The first stage of :func:`measure_drop_frame`: the row so far, the edges, the axis."""

    row: dict
    edges: EdgeFit | None  # None: nothing to measure (no drop, or the wrong imaging)
    walls: WallAxis | None
    nominal: float  # axis angle to start from when the walls did not give one (rad)
    wall_contact: bool  # the silhouette merges with a wall line (brightfield)
    first_fit: YoungLaplaceFit | None = None  # the fit the refined edges came from


def _nominal_angle(optics: Optics, shape: tuple[int, ...]) -> float:
    if optics.axis == "horizontal":
        return 0.0
    if optics.axis == "vertical":
        return np.pi / 2
    return 0.0 if shape[1] >= shape[0] else np.pi / 2


def _blank_row(imaging: str) -> dict:
    row: dict = dict.fromkeys(_NUMERIC, np.nan)
    row.update(dict.fromkeys(DROP_FLAG_COLUMNS, False))
    row.update(imaging=imaging, imaging_detected="", n_edge_points=0, method="", note="")
    row["usable"] = False
    return row


def _segment(
    image: np.ndarray,
    optics: Optics,
    imaging: str,
    walls: WallAxis | None,
    nominal: float,
    residual: CoarseResidual,
) -> tuple[Segmentation, bool, np.ndarray | None]:
    """The drop (bright blob or dark silhouette), whether it merges with a wall line, and the
    other objects cut off from its silhouette (backlit; coarse mask, or None)."""
    vertical = abs(np.sin(nominal)) > np.sqrt(0.5)
    horizontal = None if optics.axis == "auto" else not vertical
    if imaging == "brightfield":
        sil = segment_silhouette(image, axis_horizontal=horizontal, residual=residual)
        return sil.segmentation, sil.wall_contact, sil.others
    line = None
    if walls is not None:
        line = (walls.point_rc, walls.angle_rad if np.isfinite(walls.angle_rad) else nominal)
    coarse = (residual.coarse, residual.factor)  # the frame downsampled once
    seg = segment_bead(image, axis_line=line, axis_horizontal=horizontal, coarse=coarse)
    return seg, False, None


def _find_walls(
    image: np.ndarray,
    seg: Segmentation,
    optics: Optics,
    imaging: str,
    capillary_diameter_mm: float | None,
    nominal: float,
) -> tuple[WallAxis | None, float]:
    """The walls (at ``n D`` when the diameter is given), and the separation (px) of the wall
    lines seen: searched once more without ``n D`` when it rejects every pair, for the record
    only (the settings may be wrong: :func:`sdt_pipeline.checks.check_walls` compares), as a
    bead's (:mod:`~sdt_pipeline.measure.frame`)."""
    vertical = abs(np.sin(nominal)) > np.sqrt(0.5)
    expected = None
    if capillary_diameter_mm is not None:
        expected = optics.refractive_index * capillary_diameter_mm * 1e3 / optics.pixel_size_um

    def search(separation: float | None) -> WallAxis | None:
        dark = imaging == "brightfield"
        walls = find_walls(
            image, seg, vertical=vertical, expected_separation_px=separation, dark_lines=dark
        )
        if walls is None and optics.axis == "auto":
            walls = find_walls(
                image,
                seg,
                vertical=not vertical,
                expected_separation_px=separation,
                dark_lines=dark,
            )
        return walls

    walls = lines = search(expected)
    if walls is None and expected is not None:
        lines = search(None)
    return walls, (np.nan if lines is None else lines.separation_px)


def _ceiling(image: np.ndarray, seg: Segmentation, imaging: str) -> float:
    """The sensor ceiling: from the drop's box (fluorescence) or the bright field (backlit)."""
    if imaging == "brightfield":
        return sensor_ceiling(image[::2, ::2])
    return box_ceiling(image, seg)


def _drop_edges(
    image: np.ndarray,
    optics: Optics,
    imaging: str,
    walls: WallAxis | None,
    find_axis: bool,
    capillary_diameter_mm: float | None,
) -> _DropEdges:
    """Polarity check, segmentation, the capillary axis, image quality and the edge fit."""
    if imaging not in IMAGING_CHOICES:
        raise ValueError(f"imaging must be one of {IMAGING_CHOICES}, got {imaging!r}")
    row = _blank_row(imaging)
    nominal = _nominal_angle(optics, image.shape)
    residual = coarse_residual(image)
    polarity = detect_polarity(image, residual=residual)
    row["imaging_detected"] = _IMAGING_OF.get(polarity.kind or "", "")
    if polarity.kind is not None and polarity.kind != _POLARITY[imaging]:
        row["imaging_mismatch"] = True
        row["note"] = (
            f"the frame shows {_LOOKS[polarity.kind]} ({row['imaging_detected']}), not "
            f"{imaging} as [optics] imaging says: not measured"
        )
        return _DropEdges(row, None, walls, nominal, False)
    seg, wall_contact, others = _segment(image, optics, imaging, walls, nominal, residual)
    if walls is None and find_axis and seg.found:
        walls, lines_px = _find_walls(image, seg, optics, imaging, capillary_diameter_mm, nominal)
        row["wall_lines_separation_px"] = lines_px
    if walls is not None and np.isfinite(walls.angle_rad):
        nominal = walls.angle_rad
    row["snr"] = seg.snr if seg.found else 0.0
    if not seg.found:
        row["no_bead"] = True
        row["note"] = "no drop found"
        return _DropEdges(row, None, walls, nominal, wall_contact)
    bg = max(seg.background, 0.0)
    contrast = seg.peak / bg if imaging == "brightfield" and bg > 0 else seg.peak / (seg.peak + bg)
    row.update(
        contrast=contrast,
        clipped=seg.clipped,
        multiple=seg.multiple,
        low_contrast=seg.snr < LOW_SNR,
        no_axis=walls is None,
    )
    if walls is not None:
        row.update(
            wall_row_px=walls.point_rc[0],
            wall_col_px=walls.point_rc[1],
            wall_angle_deg=np.degrees(walls.angle_rad),
            wall_separation_px=walls.separation_px,
        )
    ceiling = _ceiling(image, seg, imaging)
    if imaging == "brightfield":
        if optics.camera_gamma not in (None, 1.0):  # the edge in light units, not recorded
            image = linearised(image, optics.camera_gamma)
            ceiling = _ceiling(image, seg, imaging)
        edges = _apart_from(fit_step_edges(image, seg, saturation=ceiling), others, seg.factor)
        row.update(rim_quality(image, edges))  # the rim at full resolution, not the coarse one
        row["touches_object"] = others is not None and bool(others.any())
        first = None
    else:
        edges = fit_edges(image, seg, saturation=ceiling)
        edges, first = refine_projection(image, seg, edges, optics, walls, nominal, ceiling)
    row["saturation_fraction"] = edges.saturated_fraction
    row["saturated"] = edges.saturated_fraction > SATURATED_FLAG_FRACTION
    return _DropEdges(row, edges, walls, nominal, wall_contact, first)


def _shape(
    edges: EdgeFit, optics: Optics, walls: WallAxis | None, nominal: float
) -> BeadShape | None:
    """The model-free shape of the edge points (the walls' direction to start from)."""
    if edges.boundary_px_rc.shape[0] < MIN_EDGE_POINTS:
        return None
    start = start_angle(walls, nominal)
    return bead_shape(edges, refractive_index=optics.refractive_index, axis_angle_rad=start)


def _apart_from(edges: EdgeFit, others: np.ndarray | None, factor: int) -> EdgeFit:
    """The edge points away from other objects that touched the drop (their profiles cross
    them: :func:`~sdt_pipeline.image.backlit_objects.near_others`)."""
    if others is None or not others.any():
        return edges
    keep = ~near_others(edges.boundary_px_rc, others, factor)
    return replace(edges, boundary_px_rc=edges.boundary_px_rc[keep],
                   normal_rc=edges.normal_rc[keep], sigma_px=edges.sigma_px[keep],
                   residual=edges.residual[keep])  # fmt: skip


def drop_frame_edges(
    image: np.ndarray,
    *,
    optics: Optics,
    imaging: str,
    walls: WallAxis | None = None,
    find_axis: bool = True,
    capillary_diameter_mm: float | None = None,
) -> np.ndarray:
    """The sub-pixel edge points of the drop that :func:`measure_drop_frame` measures.

    Parameters
    ----------
    image, optics, imaging, walls, find_axis, capillary_diameter_mm
        As for :func:`measure_drop_frame` (the same arguments give the same points).

    Returns
    -------
    ndarray
        ``(N, 2)`` edge points ``(row, col)`` in full-resolution pixels, along the outline;
        ``(0, 2)`` when no drop is found or the imaging does not match.
    """
    local, origin = roi_view(image, optics)
    walls = walls_moved(walls, (-origin[0], -origin[1]))
    stage = _drop_edges(local, optics, imaging, walls, find_axis, capillary_diameter_mm)
    if stage.edges is None:
        return np.empty((0, 2))
    return stage.edges.boundary_px_rc + np.asarray(origin, dtype=float)


def _touches_wall(edges: EdgeFit, walls: WallAxis | None) -> bool:
    """Whether an edge point comes within :data:`WALL_CONTACT_PX` of a wall line (walls seen in
    one strip only, without a direction, are too weak a sign to reject a frame on)."""
    if walls is None or not np.isfinite(walls.angle_rad) or edges.boundary_px_rc.shape[0] == 0:
        return False
    _, e_y = axis_vectors(walls.angle_rad)
    y = (edges.boundary_px_rc - np.asarray(walls.point_rc)) @ e_y
    return bool(np.max(np.abs(y)) >= 0.5 * walls.separation_px - WALL_CONTACT_PX)


def measure_drop_frame(
    image: np.ndarray,
    *,
    optics: Optics,
    imaging: str,
    omega_rad_s: float,
    delta_rho_kg_m3: float,
    walls: WallAxis | None = None,
    find_axis: bool = True,
    capillary_diameter_mm: float | None = None,
) -> dict:
    """Measure a liquid drop in one frame: its shape and Γ (see the module docstring).

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, any numeric dtype.
    optics : Optics
        Pixel size, refractive index ``n`` of the outer fluid, axis direction.
    imaging : {"fluorescence", "brightfield"}, keyword-only
        A fluorescent drop on a dark background, or a backlit one (a dark-rimmed silhouette).
    omega_rad_s : float, keyword-only
        Angular velocity of the capillary.
    delta_rho_kg_m3 : float, keyword-only
        ``rho_fluid - rho_drop`` (> 0).
    walls : WallAxis, keyword-only, optional
        The capillary axis when already known (other frames of the recording; frame pixels).
    find_axis : bool, keyword-only
        Look for the capillary walls in this frame when ``walls`` is not given.
    capillary_diameter_mm : float, keyword-only, optional
        Inner diameter of the capillary: only walls at the apparent separation ``n D`` count.

    Returns
    -------
    dict
        The keys of :data:`DROP_FRAME_COLUMNS`; NaN where unknown.

    Raises
    ------
    ValueError
        ``imaging`` not one of :data:`IMAGING_CHOICES`.
    RecordingError
        ``optics.roi_px`` reaches beyond the frame.
    """
    local, origin = roi_view(image, optics)
    walls = walls_moved(walls, (-origin[0], -origin[1]))
    args = (optics, imaging, omega_rad_s, delta_rho_kg_m3, walls, find_axis, capillary_diameter_mm)
    return _finish(row_to_frame(_measure(local, *args), origin))


def _measure(
    image: np.ndarray,
    optics: Optics,
    imaging: str,
    omega_rad_s: float,
    delta_rho_kg_m3: float,
    walls: WallAxis | None,
    find_axis: bool,
    capillary_diameter_mm: float | None,
) -> dict:
    """:func:`measure_drop_frame` on the region of interest (positions in its pixels)."""
    stage = _drop_edges(image, optics, imaging, walls, find_axis, capillary_diameter_mm)
    row, edges, walls = stage.row, stage.edges, stage.walls
    if edges is None:
        return row
    row["n_edge_points"] = int(edges.boundary_px_rc.shape[0])
    if row["n_edge_points"] > 0:
        row["edge_sigma_px"] = float(np.median(edges.sigma_px))
    shape = _shape(edges, optics, walls, stage.nominal)
    if shape is None:
        row["no_edge"] = True
        row["note"] = "too few edge points"
        return row
    shape_columns(row, shape, optics)
    row["touches_wall"] = stage.wall_contact or _touches_wall(edges, walls)
    unusable = [k for k in flags.DROP_UNUSABLE_FRAME_FLAGS if row[k]]
    if row["saturation_fraction"] > SATURATED_UNUSABLE_FRACTION:
        unusable.append("mostly saturated edges")
    if unusable:
        row["note"] = f"not used: {', '.join(unusable)}"
    elif not (omega_rad_s > 0 and delta_rho_kg_m3 > 0):
        row["note"] = "no Γ: needs omega_rad_s > 0 and delta_rho_kg_m3 > 0"
    else:
        fit = fit_frame(edges, shape, optics, stage.first_fit)
        gamma_columns(row, fit, optics, omega_rad_s, delta_rho_kg_m3)
        row["usable"] = bool(np.isfinite(row["Gamma_mN_m"]))
    if walls is not None:
        angle = np.radians(row["axis_angle_deg"])
        centre = (row["centroid_row_px"], row["centroid_col_px"])
        row["offset_um"] = axis_offset_um(centre, walls, angle, optics)
    return row


def _finish(row: dict) -> dict:
    """``row`` in :data:`DROP_FRAME_COLUMNS` order with its ``flags`` cell joined."""
    row["flags"] = flags.join(k for k in DROP_FLAG_COLUMNS if row[k])
    return {k: row[k] for k in DROP_FRAME_COLUMNS}
