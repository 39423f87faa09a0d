"""One frame measured: the bead's size, shape, position and the image-quality flags.

:func:`measure_frame` gives one row of the frame table (:data:`FRAME_COLUMNS`): the bead's length
``d_max_um`` (along the axis), width ``d_min_um`` (across it, divided by the refractive index),
``aspect_ratio``, volume-equivalent radius ``R0_um``, centroid, offset from the capillary axis,
image-quality figures and the flags of :data:`sdt_pipeline.flags.FRAME_FLAGS` (thresholds:
:data:`SATURATED_FLAG_FRACTION`, :data:`LOW_SNR`, :data:`MIN_EDGE_POINTS`).
:func:`frame_edges` gives the edge points that measurement fitted, :func:`frame_wall_options`
the arguments :func:`~sdt_pipeline.measure.recording.measure_recording` gave a frame.

Image coordinates are ``(row, col)`` pixels of the full frame, also with a region of interest
(``Optics.roi_px``: only that box of the frame is analysed). Offsets are signed along ``e_y`` of
:func:`sdt_pipeline.image.axis_vectors` (for a horizontal axis: positive = up the image).
``wall_lines_separation_px`` is the separation of the two wall lines a frame's own wall search
saw, even when they do not match ``capillary_diameter_mm`` (then the walls are not used, and
:mod:`sdt_pipeline.checks` compares the two). ``read_error`` says why a frame the reader lost
(flags ``unreadable``, ``missing``) has no image, naming its file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sdt_pipeline import flags
from sdt_pipeline.config import Optics
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.image import (
    EdgeFit,
    Segmentation,
    WallAxis,
    axis_vectors,
    bead_shape,
    downsample,
    find_walls,
    fit_edges,
    segment_bead,
)
from sdt_pipeline.image.poles import poles_missing
from sdt_pipeline.image.segment import box_saturation
from sdt_pipeline.image.shape import BeadShape

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "FRAME_COLUMNS",
    "axis_offset_um",
    "blank_frame_row",
    "frame_edges",
    "frame_wall_options",
    "frame_walls",
    "measure_frame",
    "roi_view",
    "row_to_frame",
    "set_frame_flags",
    "shape_columns",
    "walls_moved",
]

# Fraction of the bead's pixels at the sensor ceiling above which a frame is flagged saturated
# (its edges may still be good: saturated samples are left out of the edge fits), and above
# which it is unusable (the bead is a flat blob, its edge profiles mostly clipped).
SATURATED_FLAG_FRACTION, SATURATED_UNUSABLE_FRACTION = 0.01, 0.5
# Peak signal over background noise below which edges are unreliable.
LOW_SNR = 15.0
# A frame needs this many fitted edge points to give a shape.
MIN_EDGE_POINTS = 40
# Frames of a recording in which the walls are searched (spread evenly): the capillary is fixed.
WALL_SEARCH_FRAMES = 5

#: Columns of the frame table (``frames.csv``): identification, measurement, image quality,
#: the capillary axis, then one boolean column per frame flag and the joined ``flags``.
FRAME_COLUMNS = [
    "recording",
    "rpm",
    "omega_rad_s",
    "frame",
    "d_max_um",
    "d_min_um",
    "d_min_apparent_um",
    "aspect_ratio",
    "R0_um",
    "volume_um3",
    "area_um2",
    "centroid_row_px",
    "centroid_col_px",
    "axis_angle_deg",
    "offset_um",
    "ellipse_residual",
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
    "read_error",
    "usable",
    "steady",
    *flags.FRAME_FLAGS,
    "flags",
]
# The columns a frame's own measurement fills (not the recording's identification, not flags).
_MEASURED_COLUMNS = FRAME_COLUMNS[4:-1]


def _nominal_angle(optics: Optics, shape: tuple[int, int]) -> float:
    if optics.axis == "horizontal":
        return 0.0
    if optics.axis == "vertical":
        return np.pi / 2
    return 0.0 if shape[1] >= shape[0] else np.pi / 2  # the capillary runs along the long side


def blank_frame_row(flag: str | None = None) -> dict:
    """A frame's measured quantities before (or without) a measurement: NaN, flags false, not
    usable; ``flag`` (e.g. ``"unreadable"``) set when given."""
    row = dict.fromkeys(_MEASURED_COLUMNS, np.nan)
    row.update(dict.fromkeys(flags.FRAME_FLAGS, False))
    row["usable"] = False
    row["n_edge_points"] = 0
    row["read_error"] = ""
    if flag is not None:
        row[flag] = True
    return row


def roi_view(image: np.ndarray, optics: Optics) -> tuple[np.ndarray, tuple[int, int]]:
    """The region of interest of a frame and its top-left corner ``(row0, col0)``."""
    if optics.roi_px is None:
        return image, (0, 0)
    row0, col0, row1, col1 = optics.roi_px
    if row1 > image.shape[0] or col1 > image.shape[1]:
        raise RecordingError(
            f"[optics] roi_px {list(optics.roi_px)} reaches beyond the "
            f"{image.shape[0]} x {image.shape[1]} px frame (rows x columns)"
        )
    return np.ascontiguousarray(image[row0:row1, col0:col1]), (row0, col0)


def walls_moved(walls: WallAxis | None, shift_rc: tuple[float, float]) -> WallAxis | None:
    """``walls`` with its point moved by ``shift_rc`` (between frame and ROI pixels)."""
    if walls is None or shift_rc == (0, 0):
        return walls
    point = (walls.point_rc[0] + shift_rc[0], walls.point_rc[1] + shift_rc[1])
    return WallAxis(point_rc=point, angle_rad=walls.angle_rad, separation_px=walls.separation_px)


def row_to_frame(row: dict, origin: tuple[int, int]) -> dict:
    """A row measured in ROI pixels with its positions in frame pixels (in place)."""
    if origin != (0, 0):
        for key, add in (
            ("centroid_row_px", origin[0]),
            ("centroid_col_px", origin[1]),
            ("wall_row_px", origin[0]),
            ("wall_col_px", origin[1]),
        ):
            row[key] = row[key] + add
    return row


@dataclass
class _FrameEdges:
    """The first stage of :func:`measure_frame`: the row so far, the edge fit and the axis."""

    row: dict
    edges: EdgeFit | None  # None when no bead was found
    walls: WallAxis | None
    nominal: float  # axis angle to start from when the walls did not give one (rad)


def _segment_near_axis(
    image: np.ndarray,
    optics: Optics,
    walls: WallAxis | None,
    find_axis: bool,
    capillary_diameter_mm: float | None,
    nominal: float,
) -> tuple[Segmentation, WallAxis | None, float]:
    """The bead (the candidate on the capillary axis when it is known), the axis, and the
    separation (px) of the wall lines this search saw (NaN when it did not search or saw none).

    Without ``walls``, and with ``find_axis``, the walls are searched along the nominal
    direction, then (``axis = "auto"``) across it; two similar candidates are then decided by
    the axis found. When ``capillary_diameter_mm`` rejects every pair of lines, they are
    searched once more without it, for the record only (the settings may be wrong).
    """
    vertical = abs(np.sin(nominal)) > np.sqrt(0.5)
    horizontal = None if optics.axis == "auto" else not vertical
    coarse = downsample(image)  # once, for both segmentations

    def segment(axis: WallAxis | None) -> Segmentation:
        line = None
        if axis is not None:
            angle = axis.angle_rad if np.isfinite(axis.angle_rad) else nominal
            line = (axis.point_rc, angle)
        return segment_bead(image, axis_line=line, axis_horizontal=horizontal, coarse=coarse)

    seg = segment(walls)
    lines_px = np.nan
    if walls is None and find_axis and seg.found:
        expected = None
        if capillary_diameter_mm is not None:
            expected = optics.refractive_index * capillary_diameter_mm * 1e3 / optics.pixel_size_um
        walls = _search_walls(image, seg, optics, vertical, expected)
        lines = walls
        if walls is None and expected is not None:
            lines = _search_walls(image, seg, optics, vertical, None)
        if lines is not None:
            lines_px = lines.separation_px
        if walls is not None and seg.multiple:
            seg = segment(walls)  # two candidates: take the one on the capillary axis
    return seg, walls, lines_px


def _search_walls(
    image: np.ndarray, seg: Segmentation, optics: Optics, vertical: bool, expected: float | None
) -> WallAxis | None:
    """The walls along the nominal direction, then (``axis = "auto"``) across it."""
    walls = find_walls(image, seg, vertical=vertical, expected_separation_px=expected)
    if walls is None and optics.axis == "auto":  # the walls tell the orientation
        walls = find_walls(image, seg, vertical=not vertical, expected_separation_px=expected)
    return walls


def _image_quality(row: dict, image: np.ndarray, seg: Segmentation) -> float:
    """Contrast, saturation and the segmentation's flags into ``row``; the sensor ceiling."""
    row.update(
        contrast=seg.peak / (seg.peak + max(seg.background, 0.0)),
        clipped=seg.clipped,
        multiple=seg.multiple,
        low_contrast=seg.snr < LOW_SNR,
    )
    # saturation: the bead's box at full resolution, every other pixel
    ceiling, n_saturated = box_saturation(image, seg)
    f = seg.factor
    n_bead = max(np.count_nonzero(seg.mask) * f * f / 4.0, 1.0)
    row["saturation_fraction"] = float(n_saturated / n_bead)
    row["saturated"] = row["saturation_fraction"] > SATURATED_FLAG_FRACTION
    return ceiling


def _frame_edges(
    image: np.ndarray,
    optics: Optics,
    walls: WallAxis | None,
    find_axis: bool,
    capillary_diameter_mm: float | None,
) -> _FrameEdges:
    """Segmentation near the capillary axis, image-quality figures and the edge fit."""
    nominal = _nominal_angle(optics, image.shape)
    row = blank_frame_row()
    seg, walls, lines_px = _segment_near_axis(
        image, optics, walls, find_axis, capillary_diameter_mm, nominal
    )
    row["wall_lines_separation_px"] = lines_px
    if walls is not None and np.isfinite(walls.angle_rad):
        nominal = walls.angle_rad
    row["snr"] = seg.snr if seg.found else 0.0
    if not seg.found:
        row["no_bead"] = True
        return _FrameEdges(row, None, walls, nominal)
    ceiling = _image_quality(row, image, seg)
    row["no_axis"] = walls is None
    if walls is not None:
        row.update(
            wall_row_px=walls.point_rc[0],
            wall_col_px=walls.point_rc[1],
            wall_angle_deg=np.degrees(walls.angle_rad),
            wall_separation_px=walls.separation_px,
        )
    edges = fit_edges(image, seg, saturation=ceiling, axis_angle_rad=nominal)
    return _FrameEdges(row, edges, walls, nominal)


def frame_edges(
    image: np.ndarray,
    *,
    optics: Optics,
    walls: WallAxis | None = None,
    find_axis: bool = True,
    capillary_diameter_mm: float | None = None,
    fit: bool = False,
) -> np.ndarray | EdgeFit | None:
    """The sub-pixel edge points of the bead that :func:`measure_frame` measures.

    The same segmentation and edge fit as :func:`measure_frame` with the same arguments (it
    stops before the shape); pass the arguments it got (:func:`frame_wall_options` gives those
    :func:`~sdt_pipeline.measure.recording.measure_recording` used for a frame) to get the points
    its measurement used.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, as given to :func:`measure_frame` (same dtype for the same
        points).
    optics, walls, find_axis, capillary_diameter_mm
        As for :func:`measure_frame`.
    fit : bool
        Return the whole :class:`~sdt_pipeline.image.edges.EdgeFit` (its profiles too), in
        the frame's pixels (None when no bead is found).

    Returns
    -------
    ndarray
        ``(N, 2)`` edge points ``boundary_px_rc``: (row, col) in full-resolution pixels, in the
        order of the edge profiles (along the coarse outline); ``(0, 2)`` when no bead is found.
    """
    local, origin = roi_view(image, optics)
    walls = walls_moved(walls, (-origin[0], -origin[1]))
    stage = _frame_edges(local, optics, walls, find_axis, capillary_diameter_mm)
    if fit:
        return None if stage.edges is None else stage.edges.moved(origin)
    if stage.edges is None:
        return np.empty((0, 2))
    if origin == (0, 0):
        return stage.edges.boundary_px_rc
    return stage.edges.boundary_px_rc + np.asarray(origin, dtype=float)


def frame_walls(
    image: np.ndarray, *, optics: Optics, capillary_diameter_mm: float | None = None
) -> tuple[WallAxis | None, float]:
    """The capillary walls of a frame without measuring the bead (a skipped frame's search).

    Returns
    -------
    (WallAxis or None, float)
        The walls as :func:`measure_frame` would find them (frame pixels), and the separation
        of the lines seen (``wall_lines_separation_px``).
    """
    local, origin = roi_view(image, optics)
    nominal = _nominal_angle(optics, local.shape)
    _, walls, lines_px = _segment_near_axis(
        local, optics, None, True, capillary_diameter_mm, nominal
    )
    return walls_moved(walls, origin), lines_px


def frame_wall_options(frame_row: Mapping[str, object] | pd.Series) -> dict:
    """The ``walls`` and ``find_axis`` arguments ``measure_recording`` gave a frame.

    Parameters
    ----------
    frame_row : mapping or Series
        The frame's row of the frame table (:data:`FRAME_COLUMNS`: ``frame``, ``wall_*``).

    Returns
    -------
    dict
        ``{"walls": WallAxis or None, "find_axis": bool}``, keywords of :func:`measure_frame`
        and :func:`frame_edges`: the first :data:`WALL_SEARCH_FRAMES` frames searched the walls
        themselves, the later ones got the recording's axis recorded in their row.
    """
    if int(frame_row["frame"]) < WALL_SEARCH_FRAMES:
        return {"walls": None, "find_axis": True}
    walls = None
    if np.isfinite(frame_row["wall_row_px"]):
        walls = WallAxis(
            point_rc=(float(frame_row["wall_row_px"]), float(frame_row["wall_col_px"])),
            angle_rad=float(np.radians(frame_row["wall_angle_deg"])),
            separation_px=float(frame_row["wall_separation_px"]),
        )
    return {"walls": walls, "find_axis": False}


def measure_frame(
    image: np.ndarray,
    *,
    optics: Optics,
    walls: WallAxis | None = None,
    find_axis: bool = True,
    capillary_diameter_mm: float | None = None,
) -> dict:
    """Measure the bead in one frame.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, any numeric dtype (integer frames are not converted).
    optics : Optics
        Pixel size, refractive index, axis direction.
    walls : WallAxis, keyword-only, optional
        The capillary axis, when already known (e.g. from other frames of the recording).
    find_axis : bool, keyword-only
        Look for the capillary walls in this frame when ``walls`` is not given.
    capillary_diameter_mm : float, keyword-only, optional
        Inner diameter of the capillary (``[sample]``); when given, only walls at the apparent
        separation ``n D`` are accepted.

    Returns
    -------
    dict
        The per-frame quantities of :data:`FRAME_COLUMNS` (without ``recording``, ``rpm``,
        ``omega_rad_s``, ``frame``, ``steady``); NaN where unknown. The edge points measured
        are those of :func:`frame_edges` with the same arguments.

    Raises
    ------
    RecordingError
        ``optics.roi_px`` reaches beyond the frame.
    """
    local, origin = roi_view(image, optics)
    walls = walls_moved(walls, (-origin[0], -origin[1]))
    return row_to_frame(_measure(local, optics, walls, find_axis, capillary_diameter_mm), origin)


def _measure(
    image: np.ndarray,
    optics: Optics,
    walls: WallAxis | None,
    find_axis: bool,
    capillary_diameter_mm: float | None,
) -> dict:
    """:func:`measure_frame` on the region of interest (positions in its pixels)."""
    stage = _frame_edges(image, optics, walls, find_axis, capillary_diameter_mm)
    row, edges, walls = stage.row, stage.edges, stage.walls
    if edges is None:
        return set_frame_flags(row)
    n = optics.refractive_index
    px = optics.pixel_size_um
    row["n_edge_points"] = int(edges.boundary_px_rc.shape[0])
    if row["n_edge_points"] >= MIN_EDGE_POINTS:
        row["edge_sigma_px"] = float(np.median(edges.sigma_px))
    wall_angle = walls.angle_rad if walls is not None else np.nan
    shape = None
    if row["n_edge_points"] >= MIN_EDGE_POINTS:
        start = wall_angle if np.isfinite(wall_angle) else stage.nominal
        shape = bead_shape(
            edges,
            refractive_index=n,
            axis_angle_rad=start,
            refine_tilt=not np.isfinite(wall_angle),
        )
    if shape is None:
        row["no_edge"] = True
        return set_frame_flags(row)
    shape_columns(row, shape, optics)
    row["poles_missing"] = poles_missing(edges.normal_rc, shape.axis_angle_rad)
    row.update(area_um2=shape.area_true_px2 * px**2, ellipse_residual=shape.ellipse_residual)
    if walls is not None:
        row["offset_um"] = axis_offset_um(shape.centroid_rc, walls, shape.axis_angle_rad, optics)
    row["usable"] = not any(row[k] for k in flags.UNUSABLE_FRAME_FLAGS) and (
        row["saturation_fraction"] <= SATURATED_UNUSABLE_FRACTION
    )
    return set_frame_flags(row)


def shape_columns(row: dict, shape: BeadShape, optics: Optics) -> None:
    """The model-free shape's columns (lengths in µm, the volume's R0, the centre, the axis)
    into ``row``: a bead's and a liquid drop's frame rows share them."""
    px = optics.pixel_size_um
    volume = shape.volume_px3 * px**3
    row.update(
        d_max_um=shape.length_px * px,
        d_min_um=shape.width_true_px * px,
        d_min_apparent_um=shape.width_app_px * px,
        aspect_ratio=shape.length_px / shape.width_true_px,
        volume_um3=volume,
        R0_um=(3.0 * volume / (4.0 * np.pi)) ** (1.0 / 3.0),
        centroid_row_px=shape.centroid_rc[0],
        centroid_col_px=shape.centroid_rc[1],
        axis_angle_deg=np.degrees(shape.axis_angle_rad),
    )


def axis_offset_um(
    centroid_rc: tuple[float, float], walls: WallAxis, angle_rad: float, optics: Optics
) -> float:
    """Signed offset (µm, true) of a centroid from the capillary axis, along ``e_y``.

    Parameters
    ----------
    centroid_rc : (float, float)
        The bead's centroid, ``(row, col)`` px.
    walls : WallAxis
        The capillary axis (a point of it).
    angle_rad : float
        Direction of the bead's axis (gives ``e_y``).
    optics : Optics
        Pixel size and refractive index (the offset is apparent until divided by ``n``).
    """
    _, e_y = axis_vectors(angle_rad)
    app_px = float((np.asarray(centroid_rc) - np.asarray(walls.point_rc)) @ e_y)
    return app_px * optics.pixel_size_um / optics.refractive_index


def set_frame_flags(row: dict) -> dict:
    """``row`` with its ``flags`` cell joined from its flag columns (in column order)."""
    row["flags"] = flags.join(k for k in flags.FRAME_FLAGS if row[k])
    return row
