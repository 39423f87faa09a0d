"""Per-frame measurements of the bead, per-rpm aggregation and the quality checks.

Per frame (:func:`measure_frame`, :func:`measure_recording`, :func:`analyze_recording`): one
row with the bead's length ``d_max_um`` (along the axis), width ``d_min_um`` (across it, divided
by the refractive index), ``aspect_ratio``, volume-equivalent radius ``R0_um``, centroid, offset
from the capillary axis, and image-quality figures and flags.

Per recording (:func:`aggregate_recordings`): the steady frames' median aspect ratio with its
standard error, and the buoyancy and volume checks; :func:`bead_R0` gives the radius used
downstream.

Flags (short words, joined by ``;`` in the ``flags`` columns):

per frame
    ``no_bead`` nothing bright enough and large enough; ``clipped`` the bead touches the frame
    edge; ``saturated`` more than :data:`SATURATED_FLAG_FRACTION` of the bead at the sensor
    ceiling; ``multiple`` another bright object about as strong as the bead; ``low_contrast``
    peak signal below :data:`LOW_SNR` noise levels; ``no_edge`` too few edge profiles could be
    fitted; ``no_axis`` the capillary walls were not seen (offset unknown).
per rpm
    any frame flag carried by more than half of the frames used, plus ``transient`` (frames
    dropped while the shape settled), ``few_frames`` (fewer than :data:`MIN_FRAMES` steady
    frames), ``offset_large`` (offset above :data:`OFFSET_LARGE_FRACTION` of ``d_min``),
    ``offset_inconsistent`` (offset beyond the buoyancy bound ``delta0_um`` by more than
    :data:`OFFSET_TOLERANCE_PX` apparent pixels), ``buoyancy`` (ω below
    :func:`buoyancy_omega_rad_s`), ``volume_drift`` (``R0_um`` off the bead's median by more
    than :data:`VOLUME_DRIFT_TOLERANCE`).

Image coordinates are ``(row, col)`` pixels. Offsets are signed along ``e_y`` of
:mod:`sdt_pipeline.boundary` (for a horizontal axis: positive = up the image).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from sdt_pipeline.boundary import (
    EdgeFit,
    WallAxis,
    axis_vectors,
    bead_shape,
    find_walls,
    fit_edges,
)
from sdt_pipeline.config import Experiment, Optics, Sample
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings import Recording, read_frames
from sdt_pipeline.segment import saturation_level, segment_bead

__all__ = [
    "ASPECT_RATIO_REL_ACCURACY",
    "FRAME_COLUMNS",
    "RPM_COLUMNS",
    "BeadR0",
    "aggregate_recordings",
    "analyze_recording",
    "bead_R0",
    "buoyancy_omega_rad_s",
    "delta0_um",
    "frame_edges",
    "frame_wall_options",
    "mark_steady",
    "measure_frame",
    "measure_recording",
]

G_M_S2 = 9.80665
#: Relative accuracy (1 sigma) of a measured aspect ratio beyond its frame-to-frame scatter:
#: the bias of the edge model on renders with known truth was 0.015-0.06 % over d = 1-6 (tilt,
#: blur up to 6 um, noise; tests/test_measure_accuracy.py enforces 0.3 %). The fit propagates
#: it as the shape measurement's systematic error; G0 and Gamma are ~10x more sensitive to a
#: bias that changes across the d range than to a common one, hence a conservative value.
ASPECT_RATIO_REL_ACCURACY = 5e-4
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
# Steady-state detection: frames count as settled from the first STEADY_RUN consecutive ones
# within max(STEADY_NSIGMA robust deviations, STEADY_REL_TOL) of the median of the last half.
STEADY_RUN, STEADY_NSIGMA, STEADY_REL_TOL = 2, 4.0, 2e-3
# Fewer steady frames than this: the standard error is unreliable.
MIN_FRAMES = 5
# Offset flags (see module docstring).
OFFSET_LARGE_FRACTION = 0.02
OFFSET_TOLERANCE_PX = 3.0
# Buoyancy is negligible when its offset bound delta0 is below this fraction of R0 (for the
# paper's beads, R0 ≈ 730 µm, this gives the quoted "< 7 µm for ω > 800 rad/s").
BUOYANCY_REL_TOLERANCE = 0.01
# The bead is incompressible: R0 from the volume should agree at all rpm to this fraction.
VOLUME_DRIFT_TOLERANCE = 0.01
# Standard error of the median of n normal values is this factor times σ/√n.
_MEDIAN_SE_FACTOR = np.sqrt(np.pi / 2)
# Frame flags that make a frame unusable for the shape.
_UNUSABLE = ("no_bead", "clipped", "no_edge")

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
    "usable",
    "steady",
    "no_bead",
    "clipped",
    "saturated",
    "multiple",
    "low_contrast",
    "no_edge",
    "no_axis",
    "flags",
]
_FRAME_FLAGS = ("no_bead", "clipped", "saturated", "multiple", "low_contrast", "no_edge", "no_axis")

RPM_COLUMNS = [
    "recording",
    "rpm",
    "omega_rad_s",
    "aspect_ratio",
    "aspect_ratio_err",
    "d_max_um",
    "d_min_um",
    "R0_um",
    "R0_err_um",
    "offset_um",
    "delta0_um",
    "n_frames",
    "n_transient",
    "flags",
]


def _nominal_angle(optics: Optics, shape: tuple[int, int]) -> float:
    if optics.axis == "horizontal":
        return 0.0
    if optics.axis == "vertical":
        return np.pi / 2
    return 0.0 if shape[1] >= shape[0] else np.pi / 2  # the capillary runs along the long side


@dataclass
class _FrameEdges:
    """The first stage of :func:`measure_frame`: the row so far, the edge fit and the axis."""

    row: dict
    edges: EdgeFit | None  # None when no bead was found
    walls: WallAxis | None
    nominal: float  # axis angle to start from when the walls did not give one (rad)


def _frame_edges(
    image: np.ndarray,
    optics: Optics,
    walls: WallAxis | None,
    find_axis: bool,
    capillary_diameter_mm: float | None,
) -> _FrameEdges:
    """Segmentation near the capillary axis, image-quality figures and the edge fit."""
    n = optics.refractive_index
    px = optics.pixel_size_um
    nominal = _nominal_angle(optics, image.shape)
    vertical = abs(np.sin(nominal)) > np.sqrt(0.5)
    row = dict.fromkeys(FRAME_COLUMNS[4:-1], np.nan)
    row.update(dict.fromkeys(_FRAME_FLAGS, False))
    row["usable"] = False
    row["n_edge_points"] = 0
    horizontal = None if optics.axis == "auto" else not vertical

    def segment(axis: WallAxis | None):
        line = None
        if axis is not None:
            angle = axis.angle_rad if np.isfinite(axis.angle_rad) else nominal
            line = (axis.point_rc, angle)
        return segment_bead(image, axis_line=line, axis_horizontal=horizontal)

    seg = segment(walls)
    if walls is None and find_axis and seg.found:
        expected = None
        if capillary_diameter_mm is not None:
            expected = n * capillary_diameter_mm * 1e3 / px
        walls = find_walls(image, seg, vertical=vertical, expected_separation_px=expected)
        if walls is None and optics.axis == "auto":  # the walls tell the orientation
            walls = find_walls(image, seg, vertical=not vertical, expected_separation_px=expected)
        if walls is not None and seg.multiple:
            seg = segment(walls)  # two candidates: take the one on the capillary axis
    if walls is not None and np.isfinite(walls.angle_rad):
        nominal = walls.angle_rad
    row["snr"] = seg.snr if seg.found else 0.0
    if not seg.found:
        row["no_bead"] = True
        return _FrameEdges(row, None, walls, nominal)
    row.update(
        contrast=seg.peak / (seg.peak + max(seg.background, 0.0)),
        clipped=seg.clipped,
        multiple=seg.multiple,
        low_contrast=seg.snr < LOW_SNR,
    )
    # saturation: the bead's box at full resolution, every other pixel
    rr, cc = np.nonzero(seg.mask)
    f = seg.factor
    box = image[rr.min() * f : (rr.max() + 1) * f : 2, cc.min() * f : (cc.max() + 1) * f : 2]
    ceiling = saturation_level(float(box.max()))
    n_bead = max(seg.mask.sum() * f * f / 4.0, 1.0)
    row["saturation_fraction"] = float(np.count_nonzero(box >= ceiling) / n_bead)
    row["saturated"] = row["saturation_fraction"] > SATURATED_FLAG_FRACTION
    row["no_axis"] = walls is None
    if walls is not None:
        row.update(
            wall_row_px=walls.point_rc[0],
            wall_col_px=walls.point_rc[1],
            wall_angle_deg=np.degrees(walls.angle_rad),
            wall_separation_px=walls.separation_px,
        )
    return _FrameEdges(row, fit_edges(image, seg, saturation=ceiling), walls, nominal)


def frame_edges(
    image: np.ndarray,
    *,
    optics: Optics,
    walls: WallAxis | None = None,
    find_axis: bool = True,
    capillary_diameter_mm: float | None = None,
) -> np.ndarray:
    """The sub-pixel edge points of the bead that :func:`measure_frame` measures.

    The same segmentation and edge fit as :func:`measure_frame` with the same arguments (it
    stops before the shape); pass the arguments it got (:func:`frame_wall_options` gives those
    :func:`measure_recording` used for a frame) to get the points its measurement used.

    Parameters
    ----------
    image : ndarray
        2-D ``(row, col)`` frame, as given to :func:`measure_frame` (same dtype for the same
        points).
    optics, walls, find_axis, capillary_diameter_mm
        As for :func:`measure_frame`.

    Returns
    -------
    ndarray
        ``(N, 2)`` edge points ``boundary_px_rc``: (row, col) in full-resolution pixels, in the
        order of the edge profiles (along the coarse outline); ``(0, 2)`` when no bead is found.
    """
    stage = _frame_edges(image, optics, walls, find_axis, capillary_diameter_mm)
    if stage.edges is None:
        return np.empty((0, 2))
    return stage.edges.boundary_px_rc


def frame_wall_options(frame_row) -> dict:
    """The ``walls`` and ``find_axis`` arguments :func:`measure_recording` gave a frame.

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
    """
    stage = _frame_edges(image, optics, walls, find_axis, capillary_diameter_mm)
    row, edges, walls = stage.row, stage.edges, stage.walls
    if edges is None:
        return _finish(row)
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
        return _finish(row)
    volume = shape.volume_px3 * px**3
    row.update(
        d_max_um=shape.length_px * px,
        d_min_um=shape.width_true_px * px,
        d_min_apparent_um=shape.width_app_px * px,
        aspect_ratio=shape.length_px / shape.width_true_px,
        volume_um3=volume,
        R0_um=(3.0 * volume / (4.0 * np.pi)) ** (1.0 / 3.0),
        area_um2=shape.area_true_px2 * px**2,
        centroid_row_px=shape.centroid_rc[0],
        centroid_col_px=shape.centroid_rc[1],
        axis_angle_deg=np.degrees(shape.axis_angle_rad),
        ellipse_residual=shape.ellipse_residual,
    )
    if walls is not None:
        row["offset_um"] = _offset_um(shape.centroid_rc, walls, shape.axis_angle_rad, optics)
    row["usable"] = not any(row[k] for k in _UNUSABLE) and (
        row["saturation_fraction"] <= SATURATED_UNUSABLE_FRACTION
    )
    return _finish(row)


def _offset_um(centroid_rc, walls: WallAxis, angle_rad: float, optics: Optics) -> float:
    _, e_y = axis_vectors(angle_rad)
    app_px = float((np.asarray(centroid_rc) - np.asarray(walls.point_rc)) @ e_y)
    return app_px * optics.pixel_size_um / optics.refractive_index


def _finish(row: dict) -> dict:
    row["flags"] = ";".join(k for k in _FRAME_FLAGS if row[k])
    return row


def _median_walls(rows: list[dict]) -> WallAxis | None:
    """The capillary axis from the frames that saw the walls (median of each quantity)."""
    seen = [r for r in rows if np.isfinite(r["wall_row_px"])]
    if not seen:
        return None
    angles = np.array([r["wall_angle_deg"] for r in seen], float)
    finite = angles[np.isfinite(angles)]
    return WallAxis(
        point_rc=(
            float(np.median([r["wall_row_px"] for r in seen])),
            float(np.median([r["wall_col_px"] for r in seen])),
        ),
        angle_rad=float(np.radians(np.median(finite))) if finite.size else np.nan,
        separation_px=float(np.median([r["wall_separation_px"] for r in seen])),
    )


def measure_recording(
    frames: Iterable[np.ndarray],
    *,
    optics: Optics,
    rpm: float,
    name: str = "",
    capillary_diameter_mm: float | None = None,
) -> pd.DataFrame:
    """Measure every frame of a recording (streamed: frames are not kept).

    The capillary walls are searched in the first :data:`WALL_SEARCH_FRAMES` frames (the
    capillary does not move); later frames use the median of what was found, and at the end
    every frame's ``offset_um`` is taken from the recording's median axis. The steady frames
    are then marked (:func:`mark_steady`).

    Parameters
    ----------
    frames : iterable of ndarray
        The recording's 2-D ``(row, col)`` frames.
    optics : Optics, keyword-only
    rpm : float, keyword-only
        Rotation speed of the recording.
    name : str, keyword-only
        Recording name for the ``recording`` column.
    capillary_diameter_mm : float, keyword-only, optional
        See :func:`measure_frame`.

    Returns
    -------
    DataFrame
        One row per frame, columns :data:`FRAME_COLUMNS`.
    """
    rows: list[dict] = []
    walls = None
    for i, img in enumerate(frames):
        searching = i < WALL_SEARCH_FRAMES
        row = measure_frame(
            img,
            optics=optics,
            walls=None if searching else walls,
            find_axis=searching,
            capillary_diameter_mm=capillary_diameter_mm,
        )
        if searching:
            walls = _median_walls([*rows, row])
        row.update(recording=name, rpm=float(rpm), omega_rad_s=2 * np.pi * rpm / 60, frame=i)
        rows.append(row)
    walls = _median_walls(rows)
    for row in rows:
        row["no_axis"] = walls is None
        if walls is not None and np.isfinite(row["centroid_row_px"]):
            centroid = (row["centroid_row_px"], row["centroid_col_px"])
            angle = np.radians(row["axis_angle_deg"])
            row["offset_um"] = _offset_um(centroid, walls, angle, optics)
        _finish(row)
    df = pd.DataFrame(rows, columns=FRAME_COLUMNS)
    if len(df):
        df["steady"] = mark_steady(df)
    return df


def analyze_recording(recording: Recording, experiment: Experiment) -> pd.DataFrame:
    """Read and measure one recording; a pure function of the file and the settings.

    Parameters
    ----------
    recording : Recording
    experiment : Experiment

    Returns
    -------
    DataFrame
        One row per frame (:data:`FRAME_COLUMNS`).

    Raises
    ------
    RecordingError
        Unreadable or truncated file; no frame in which the bead could be measured (no bead,
        bead cut by the frame edge, all frames saturated, two similar blobs in most frames...),
        the message naming the file and the reason.
    """
    frames = read_frames(recording.path, native=True)
    df = measure_recording(
        frames,
        optics=experiment.optics,
        rpm=recording.rpm,
        name=recording.name,
        capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
    )
    n = len(df)
    if n == 0:
        raise RecordingError(f"{recording.path}: no frames")
    reasons = {
        "no_bead": (df["no_bead"], "no bead found (nothing bright and large enough)"),
        "clipped": (df["clipped"], "the bead is cut by the frame edge"),
        "saturated": (
            df["saturation_fraction"] > SATURATED_UNUSABLE_FRACTION,
            "the bead is saturated (over half of it at the sensor ceiling)",
        ),
        "multiple": (
            df["multiple"] & df["no_axis"],
            "two similar bright objects and no capillary axis to tell which is the bead",
        ),
        "no_edge": (df["no_edge"], "the bead's edge could not be fitted"),
    }
    for hit, text in reasons.values():
        if hit.sum() > n / 2:
            raise RecordingError(f"{recording.path}: {text} in {int(hit.sum())} of {n} frames")
    if not df["usable"].any():
        raise RecordingError(f"{recording.path}: the bead could not be measured in any frame")
    return df


def mark_steady(frames_df: pd.DataFrame) -> pd.Series:
    """Which frames are past the transient that follows a change of speed.

    The reference is the median aspect ratio of the last half of the usable frames; the
    transient ends at the first of :data:`STEADY_RUN` consecutive frames inside the band
    ``max(STEADY_NSIGMA × robust σ, STEADY_REL_TOL × reference)`` around it.

    Parameters
    ----------
    frames_df : DataFrame
        One recording's frames, in order, with ``aspect_ratio`` and ``usable``.

    Returns
    -------
    Series of bool
    """
    usable = frames_df["usable"].to_numpy(bool)
    steady = np.zeros(len(frames_df), bool)
    idx = np.nonzero(usable)[0]
    if idx.size < MIN_FRAMES:
        steady[idx] = True  # too few frames to tell a transient
        return pd.Series(steady, index=frames_df.index)
    d = frames_df["aspect_ratio"].to_numpy(float)[idx]
    tail = d[d.size // 2 :]
    ref = np.median(tail)
    robust_sd = 1.4826 * np.median(np.abs(tail - ref))
    tol = max(STEADY_NSIGMA * robust_sd, STEADY_REL_TOL * ref)
    inside = np.abs(d - ref) <= tol
    # the transient is the leading run before the first STEADY_RUN frames in a row in the band
    # (later isolated excursions are noise, and the medians downstream are robust to them)
    run = np.convolve(inside.astype(int), np.ones(STEADY_RUN, int), mode="valid") == STEADY_RUN
    first = int(np.argmax(run)) if run.any() else d.size - 1
    steady[idx[first:]] = True
    return pd.Series(steady, index=frames_df.index)


def delta0_um(sample: Sample, omega_rad_s) -> np.ndarray:
    """Largest buoyancy offset ``Δρ g / (ρ_fluid ω²)`` of the bead from the axis.

    Parameters
    ----------
    sample : Sample
        Densities of the bead and the fluid.
    omega_rad_s : array_like
        Angular velocities (rad/s).

    Returns
    -------
    ndarray
        The inviscid bound (µm, true); viscous drag only reduces the offset.
    """
    omega = np.asarray(omega_rad_s, float)
    return sample.delta_rho_kg_m3 * G_M_S2 / (sample.rho_fluid_kg_m3 * omega**2) * 1e6


def buoyancy_omega_rad_s(sample: Sample, R0_um: float) -> float:
    """ω above which buoyancy is negligible: ``delta0 < BUOYANCY_REL_TOLERANCE × R0``.

    Parameters
    ----------
    sample : Sample
        Densities of the bead and the fluid.
    R0_um : float
        The bead's radius at rest.

    Returns
    -------
    float
        Angular velocity (rad/s).
    """
    return float(
        np.sqrt(
            sample.delta_rho_kg_m3
            * G_M_S2
            / (sample.rho_fluid_kg_m3 * BUOYANCY_REL_TOLERANCE * R0_um * 1e-6)
        )
    )


@dataclass(frozen=True)
class BeadR0:
    """The bead's radius at rest used downstream.

    Attributes
    ----------
    R0_um, R0_err_um : float
        Radius and its uncertainty.
    source : str
        ``"config"`` (``[sample] R0_um``) or ``"volume"`` (median over the steady rpms).
    spread_rel : float
        Relative spread (max − min over median) of the per-rpm ``R0_um`` (volume drift).
    n_rpm : int
        Recordings the median was taken over.
    omega_buoyancy_rad_s : float
        ω above which buoyancy is negligible for this bead.
    """

    R0_um: float
    R0_err_um: float
    source: str
    spread_rel: float
    n_rpm: int
    omega_buoyancy_rad_s: float


def _se_median(values: np.ndarray) -> float:
    if values.size < 2:
        return np.nan
    return float(_MEDIAN_SE_FACTOR * np.std(values, ddof=1) / np.sqrt(values.size))


def bead_R0(rpm_df: pd.DataFrame, *, experiment: Experiment) -> BeadR0:
    """The bead's R0: ``[sample] R0_um`` if set, else the median of the per-rpm ``R0_um``.

    Parameters
    ----------
    rpm_df : DataFrame
        Output of :func:`aggregate_recordings` (or its per-rpm part), with ``R0_um``,
        ``R0_err_um`` and ``flags``.
    experiment : Experiment, keyword-only

    Returns
    -------
    BeadR0
    """
    bad = ("clipped", "saturated", "multiple", "few_frames")
    flags = rpm_df["flags"].fillna("").astype(str)
    good = rpm_df[~flags.apply(lambda s: any(b in s.split(";") for b in bad))]
    if good.empty:
        good = rpm_df
    r0 = good["R0_um"].to_numpy(float)
    r0 = r0[np.isfinite(r0)]
    med = float(np.median(r0)) if r0.size else np.nan
    spread = float(np.ptp(r0) / med) if r0.size >= 2 else 0.0
    if r0.size >= 2:
        err = _se_median(r0)
    elif r0.size == 1:
        err = float(good["R0_err_um"].to_numpy(float)[0])
    else:
        err = np.nan
    sample = experiment.sample
    if sample.R0_um is not None:
        value = sample.R0_um
        value_err = sample.R0_err_um if sample.R0_err_um is not None else 0.0
        source = "config"
    else:
        value, value_err, source = med, err, "volume"
    omega_b = buoyancy_omega_rad_s(sample, value) if np.isfinite(value) else np.nan
    return BeadR0(
        R0_um=float(value),
        R0_err_um=float(value_err),
        source=source,
        spread_rel=spread,
        n_rpm=int(r0.size),
        omega_buoyancy_rad_s=omega_b,
    )


def aggregate_recordings(frames_df: pd.DataFrame, *, experiment: Experiment) -> pd.DataFrame:
    """One row per recording from the steady, usable frames, with the quality flags.

    Parameters
    ----------
    frames_df : DataFrame
        Per-frame rows of one bead's recordings (:data:`FRAME_COLUMNS`), e.g. the
        concatenated outputs of :func:`analyze_recording`.
    experiment : Experiment, keyword-only

    Returns
    -------
    DataFrame
        Columns :data:`RPM_COLUMNS`, sorted by rpm. ``aspect_ratio`` is the median over the
        steady frames and ``aspect_ratio_err`` its standard error (``sqrt(π/2) σ/√n``).
    """
    optics, sample = experiment.optics, experiment.sample
    rows = []
    for (name, rpm), grp in frames_df.groupby(["recording", "rpm"], sort=False):
        used = grp[grp["steady"] & grp["usable"]]
        flags = []
        n_transient = int((grp["usable"] & ~grp["steady"]).sum())
        if n_transient:
            flags.append("transient")
        for flag in ("saturated", "multiple", "low_contrast", "no_axis"):
            if len(used) and used[flag].mean() > 0.5:
                flags.append(flag)
        if len(used) < MIN_FRAMES:
            flags.append("few_frames")
        omega = 2 * np.pi * float(rpm) / 60
        ar = used["aspect_ratio"].to_numpy(float)
        r0 = used["R0_um"].to_numpy(float)
        offs = used["offset_um"].to_numpy(float)
        offs = offs[np.isfinite(offs)]
        row = {
            "recording": name,
            "rpm": float(rpm),
            "omega_rad_s": omega,
            "aspect_ratio": float(np.median(ar)) if ar.size else np.nan,
            "aspect_ratio_err": _se_median(ar),
            "d_max_um": float(used["d_max_um"].median()) if len(used) else np.nan,
            "d_min_um": float(used["d_min_um"].median()) if len(used) else np.nan,
            "R0_um": float(np.median(r0)) if r0.size else np.nan,
            "R0_err_um": _se_median(r0),
            "offset_um": float(np.median(offs)) if offs.size else np.nan,
            "delta0_um": float(delta0_um(sample, omega)),
            "n_frames": len(used),
            "n_transient": n_transient,
        }
        if np.isfinite(row["offset_um"]):
            off = abs(row["offset_um"])
            if off > OFFSET_LARGE_FRACTION * row["d_min_um"]:
                flags.append("offset_large")
            slack = OFFSET_TOLERANCE_PX * optics.pixel_size_um / optics.refractive_index
            if off > row["delta0_um"] + slack:
                flags.append("offset_inconsistent")
        row["flags"] = ";".join(flags)
        rows.append(row)
    out = pd.DataFrame(rows, columns=RPM_COLUMNS)
    if out.empty:
        return out
    out = out.sort_values(["rpm", "recording"], ignore_index=True)
    bead = bead_R0(out, experiment=experiment)
    ref = bead.R0_um if bead.source == "volume" else float(np.nanmedian(out["R0_um"]))
    for i in out.index:
        extra = []
        if np.isfinite(bead.omega_buoyancy_rad_s) and out.at[i, "omega_rad_s"] < (
            bead.omega_buoyancy_rad_s
        ):
            extra.append("buoyancy")
        r0 = out.at[i, "R0_um"]
        if np.isfinite(r0) and np.isfinite(ref) and abs(r0 / ref - 1) > VOLUME_DRIFT_TOLERANCE:
            extra.append("volume_drift")
        if extra:
            out.at[i, "flags"] = ";".join([f for f in [out.at[i, "flags"], *extra] if f])
    return out
