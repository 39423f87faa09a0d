"""A recording measured frame by frame: the capillary axis, the steady frames, bad recordings.

:func:`measure_recording` measures every frame (:func:`~sdt_pipeline.measure.frame.measure_frame`)
with the capillary axis of the whole recording and marks the steady frames
(:func:`mark_steady`); :func:`analyze_recording` reads the recording's file first and refuses a
recording in which the bead cannot be measured.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from sdt_pipeline.config import Experiment, Optics
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.image import WallAxis
from sdt_pipeline.measure.frame import (
    FRAME_COLUMNS,
    SATURATED_UNUSABLE_FRACTION,
    WALL_SEARCH_FRAMES,
    axis_offset_um,
    measure_frame,
    set_frame_flags,
)
from sdt_pipeline.physics import omega_from_rpm, robust_sigma
from sdt_pipeline.recordings import Recording, read_frames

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


def measure_recording(
    frames: Iterable[np.ndarray],
    *,
    optics: Optics,
    rpm: float,
    name: str = "",
    capillary_diameter_mm: float | None = None,
) -> pd.DataFrame:
    """Measure every frame of a recording (streamed: frames are not kept).

    The capillary walls are searched in the first
    :data:`~sdt_pipeline.measure.frame.WALL_SEARCH_FRAMES` frames (the capillary does not move);
    later frames use the median of what was found, and at the end every frame's ``offset_um`` is
    taken from the recording's median axis. The steady frames are then marked
    (:func:`mark_steady`).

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
        See :func:`~sdt_pipeline.measure.frame.measure_frame`.

    Returns
    -------
    DataFrame
        One row per frame, columns :data:`~sdt_pipeline.measure.frame.FRAME_COLUMNS`.
    """
    rows: list[dict] = []
    walls = None
    omega = float(omega_from_rpm(rpm))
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
        row.update(recording=name, rpm=float(rpm), omega_rad_s=omega, frame=i)
        rows.append(row)
    walls = _median_walls(rows)
    for row in rows:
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


def _refuse_unmeasurable(df: pd.DataFrame, recording: Recording) -> None:
    """Raise :class:`RecordingError` when most frames share one reason not to be measured."""
    n = len(df)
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
    if len(df) == 0:
        raise RecordingError(f"{recording.path}: no frames")
    _refuse_unmeasurable(df, recording)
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
    tol = max(STEADY_NSIGMA * robust_sigma(tail, centre=ref), STEADY_REL_TOL * ref)
    inside = np.abs(d - ref) <= tol
    # the transient is the leading run before the first STEADY_RUN frames in a row in the band
    # (later isolated excursions are noise, and the medians downstream are robust to them)
    run = np.convolve(inside.astype(int), np.ones(STEADY_RUN, int), mode="valid") == STEADY_RUN
    first = int(np.argmax(run)) if run.any() else d.size - 1
    steady[idx[first:]] = True
    return pd.Series(steady, index=frames_df.index)
