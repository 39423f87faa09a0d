"""A recording measured frame by frame: the capillary axis, the steady frames, bad recordings.

:func:`measure_recording` measures every frame (:func:`~sdt_pipeline.measure.frame.measure_frame`)
with the capillary axis of the whole recording and marks the steady frames
(:func:`mark_steady`); :func:`analyze_recording` reads the recording's file first and refuses a
recording in which the bead cannot be measured.

A frame the reader lost (:class:`~sdt_pipeline.recordings.FrameRead` without image) is one row
flagged ``unreadable`` or ``missing``; a frame left out by ``[recordings] skip_frames`` is one
row flagged ``skipped`` (not measured; the first ones still serve the search for the capillary
walls, which do not move). Neither is usable; every loss stays visible in the table.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.config import Experiment, FrameSkip, Optics
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.image import WallAxis
from sdt_pipeline.measure.frame import (
    FRAME_COLUMNS,
    SATURATED_UNUSABLE_FRACTION,
    WALL_SEARCH_FRAMES,
    axis_offset_um,
    blank_frame_row,
    frame_walls,
    measure_frame,
    set_frame_flags,
)
from sdt_pipeline.physics import omega_from_rpm, robust_sigma
from sdt_pipeline.recordings import FrameRead, Recording, iter_frames

__all__ = ["MIN_FRAMES", "analyze_recording", "mark_steady", "measure_recording"]

# Steady-state detection: frames count as settled from the first STEADY_RUN consecutive ones
# within max(STEADY_NSIGMA robust deviations, STEADY_REL_TOL) of the median of the last half.
STEADY_RUN, STEADY_NSIGMA, STEADY_REL_TOL = 2, 4.0, 2e-3
#: Fewer steady frames than this: the standard error is unreliable (and no transient is told).
MIN_FRAMES = 5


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


def _skipped_row(
    image: np.ndarray, optics: Optics, capillary_diameter_mm: float | None, searching: bool
) -> dict:
    """The row of a frame left out by ``skip_frames``: walls only (when searched), no bead."""
    row = blank_frame_row("skipped")
    if searching:
        walls, lines_px = frame_walls(
            image, optics=optics, capillary_diameter_mm=capillary_diameter_mm
        )
        row["wall_lines_separation_px"] = lines_px
        if walls is not None:
            row.update(
                wall_row_px=walls.point_rc[0],
                wall_col_px=walls.point_rc[1],
                wall_angle_deg=np.degrees(walls.angle_rad),
                wall_separation_px=walls.separation_px,
            )
    return row


def measure_recording(
    frames: Iterable[np.ndarray | FrameRead],
    *,
    optics: Optics,
    rpm: float,
    name: str = "",
    capillary_diameter_mm: float | None = None,
    skip_frames: FrameSkip | None = None,
) -> pd.DataFrame:
    """Measure every frame of a recording (streamed: frames are not kept).

    The capillary walls are searched in the first
    :data:`~sdt_pipeline.measure.frame.WALL_SEARCH_FRAMES` frames (the capillary does not move);
    later frames use the median of what was found, and at the end every frame's ``offset_um`` is
    taken from the recording's median axis. The steady frames are then marked
    (:func:`mark_steady`).

    Parameters
    ----------
    frames : iterable of ndarray or FrameRead
        The recording's 2-D ``(row, col)`` frames, or the frame slots of
        :func:`~sdt_pipeline.recordings.iter_frames` (a lost frame becomes a row flagged
        ``unreadable`` or ``missing``).
    optics : Optics, keyword-only
    rpm : float, keyword-only
        Rotation speed of the recording.
    name : str, keyword-only
        Recording name for the ``recording`` column.
    capillary_diameter_mm : float, keyword-only, optional
        See :func:`~sdt_pipeline.measure.frame.measure_frame`.
    skip_frames : FrameSkip, keyword-only, optional
        Frames not measured (rows flagged ``skipped``).

    Returns
    -------
    DataFrame
        One row per frame, columns :data:`~sdt_pipeline.measure.frame.FRAME_COLUMNS`.
    """
    rows: list[dict] = []
    walls = None
    omega = float(omega_from_rpm(rpm))
    for i, item in enumerate(frames):
        read = item if isinstance(item, FrameRead) else FrameRead(i, item)
        searching = read.index < WALL_SEARCH_FRAMES
        if read.image is None:
            row = blank_frame_row(read.loss or "unreadable")
            row["read_error"] = read.reason
        elif skip_frames and read.index in skip_frames:
            row = _skipped_row(read.image, optics, capillary_diameter_mm, searching)
        else:
            row = measure_frame(
                read.image,
                optics=optics,
                walls=None if searching else walls,
                find_axis=searching,
                capillary_diameter_mm=capillary_diameter_mm,
            )
        if searching:
            walls = _median_walls([*rows, row])
        row.update(recording=name, rpm=float(rpm), omega_rad_s=omega, frame=read.index)
        rows.append(row)
    walls = _median_walls(rows)
    for row in rows:
        if not _measured(row):
            set_frame_flags(row)
            continue
        row["no_axis"] = walls is None
        if walls is not None and np.isfinite(row["centroid_row_px"]):
            centroid = (row["centroid_row_px"], row["centroid_col_px"])
            angle = np.radians(row["axis_angle_deg"])
            row["offset_um"] = axis_offset_um(centroid, walls, angle, optics)
        set_frame_flags(row)
    df = pd.DataFrame(rows, columns=FRAME_COLUMNS)
    if len(df):
        df["steady"] = mark_steady(df)
    return df


def _measured(row: dict | pd.Series) -> bool:
    """Whether a frame was measured (neither lost by the reader nor skipped)."""
    return not (any(row[f] for f in flags.LOST_FRAME_FLAGS) or row["skipped"])


def _refuse_unmeasurable(df: pd.DataFrame, recording: Recording) -> None:
    """Raise :class:`RecordingError` when no frame could be measured, or most measured frames
    share one reason not to be measured."""
    lost = df[list(flags.LOST_FRAME_FLAGS)].any(axis=1).to_numpy(bool)
    skipped = df["skipped"].to_numpy(bool)
    if lost.all():
        raise RecordingError(
            f"{recording.path}: none of its {len(df)} frames could be read "
            f"(first: {df['read_error'].iloc[0]})"
        )
    measured = df[~lost & ~skipped]
    if measured.empty:
        raise RecordingError(
            f"{recording.path}: every frame that could be read is left out by "
            "[recordings] skip_frames"
        )
    n = len(measured)
    reasons = {
        "no_bead": (measured["no_bead"], "no bead found (nothing bright and large enough)"),
        "clipped": (measured["clipped"], "the bead is cut by the frame edge"),
        "saturated": (
            measured["saturation_fraction"] > SATURATED_UNUSABLE_FRACTION,
            "the bead is saturated (over half of it at the sensor ceiling)",
        ),
        "multiple": (
            measured["multiple"] & measured["no_axis"],
            "two similar bright objects and no capillary axis to tell which is the bead",
        ),
        "no_edge": (measured["no_edge"], "the bead's edge could not be fitted"),
    }
    of = "" if n == len(df) else " measured"
    for hit, text in reasons.values():
        if hit.sum() > n / 2:
            raise RecordingError(f"{recording.path}: {text} in {int(hit.sum())} of {n}{of} frames")
    if not measured["usable"].any():
        raise RecordingError(f"{recording.path}: the bead could not be measured in any frame")


def analyze_recording(recording: Recording, experiment: Experiment) -> pd.DataFrame:
    """Read and measure one recording; a pure function of the file and the settings.

    Parameters
    ----------
    recording : Recording
    experiment : Experiment

    Returns
    -------
    DataFrame
        One row per frame (:data:`~sdt_pipeline.measure.frame.FRAME_COLUMNS`).

    Frames that cannot be read are rows flagged ``unreadable`` (or ``missing`` for the end of a
    truncated video), frames of ``experiment.skip_frames`` rows flagged ``skipped``; the
    recording is kept as long as some frame can be measured.

    Raises
    ------
    RecordingError
        The file cannot be read at all (empty, not a video, no frame decodable); no frame in
        which the bead could be measured (no bead, bead cut by the frame edge, all frames
        saturated, two similar blobs in most frames, every frame skipped...); a region of
        interest beyond the frame. The message names the file and the reason.
    """
    try:
        df = measure_recording(
            iter_frames(recording.path, native=True),
            optics=experiment.optics,
            rpm=recording.rpm,
            name=recording.name,
            capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
            skip_frames=experiment.skip_frames,
        )
    except RecordingError as exc:
        message = str(exc)
        if not message.startswith(str(recording.path)):
            message = f"{recording.path}: {message}"
        raise RecordingError(message) from None
    if len(df) == 0:
        raise RecordingError(f"{recording.path}: no frames")
    _refuse_unmeasurable(df, recording)
    return df


def mark_steady(frames_df: pd.DataFrame) -> pd.Series:
    """Which frames are past the transient that follows a change of speed.

    The reference is the median aspect ratio of the last half of the usable frames; the
    transient ends at the first of :data:`STEADY_RUN` consecutive frames inside the band
    ``max(STEADY_NSIGMA × robust σ, STEADY_REL_TOL × reference)`` around it. When no such run
    exists, no frame is steady; with fewer than :data:`MIN_FRAMES` usable frames, all are.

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
        steady[idx] = True  # too few frames to tell a transient (the speed: few_frames)
        return pd.Series(steady, index=frames_df.index)
    d = frames_df["aspect_ratio"].to_numpy(float)[idx]
    tail = d[d.size // 2 :]
    ref = np.median(tail)
    tol = max(STEADY_NSIGMA * robust_sigma(tail, centre=ref), STEADY_REL_TOL * ref)
    inside = np.abs(d - ref) <= tol
    # the transient is the leading run before the first STEADY_RUN frames in a row in the band
    # (later isolated excursions are noise, and the medians downstream are robust to them)
    run = np.convolve(inside.astype(int), np.ones(STEADY_RUN, int), mode="valid") == STEADY_RUN
    if run.any():  # else no frame settled: none is steady (the speed is flagged not_steady)
        steady[idx[int(np.argmax(run)) :]] = True
    return pd.Series(steady, index=frames_df.index)
