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

from collections.abc import Iterable, Sequence

import numpy as np

from sdt_pipeline import flags
from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.config import Experiment, FrameSkip, Optics
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.measure.frame import (
    FRAME_COLUMNS,
    SATURATED_UNUSABLE_FRACTION,
    axis_offset_um,
    set_frame_flags,
)
from sdt_pipeline.measure.relaxation import run_frame_columns
from sdt_pipeline.measure.shared import MIN_FRAMES, median_walls
from sdt_pipeline.measure.spans import measure_frame_rows, measure_whole
from sdt_pipeline.physics import robust_sigma
from sdt_pipeline.recordings import FrameRead, Recording

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = [
    "MIN_FRAMES",
    "OUTLIER_NSIGMA",
    "OUTLIER_REL_FLOOR",
    "analyze_recording",
    "finish_recording",
    "mark_outliers",
    "mark_steady",
    "measure_recording",
]

# Steady-state detection: frames count as settled from the first STEADY_RUN consecutive ones
# within max(STEADY_NSIGMA robust deviations, STEADY_REL_TOL) of the median of the last half.
STEADY_RUN, STEADY_NSIGMA, STEADY_REL_TOL = 2, 4.0, 2e-3
#: A steady frame is an ``outlier`` when its d is further from its speed's median than this
#: many robust σ of the speed's steady frames (5 σ: no false alarm in ~10⁶ Gaussian frames)
#: and than this fraction of it (2.5 × the steady band: beyond what a settled shape moves).
OUTLIER_NSIGMA, OUTLIER_REL_FLOOR = 5.0, 2.5 * STEADY_REL_TOL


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
    rows = list(
        measure_frame_rows(
            frames,
            optics=optics,
            rpm=rpm,
            name=name,
            capillary_diameter_mm=capillary_diameter_mm,
            skip_frames=skip_frames,
        )
    )
    return _frame_table(rows, optics)


def _frame_table(rows: list[dict], optics: Optics) -> pd.DataFrame:
    """The recording-wide pass: every frame's offset from the recording's median axis, the
    flags, the table and its steady frames."""
    walls = median_walls(rows)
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
        if (outlier := mark_outliers(df)).any():
            df.loc[outlier, "outlier"] = True
            df.loc[outlier, "usable"] = False
            df.loc[outlier, "flags"] = df.loc[outlier, "flags"].map(
                lambda cell: flags.join([*flags.split(cell), "outlier"])
            )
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
        rows = measure_whole(recording, experiment)  # decoding ahead in a thread
    except RecordingError as exc:
        return finish_recording((), recording, experiment, error=str(exc))
    return finish_recording(rows, recording, experiment)


def finish_recording(
    rows: Sequence[dict], recording: Recording, experiment: Experiment, *, error: str | None = None
) -> pd.DataFrame:
    """A recording's frame table from the rows of its frames (measured in one pass or in spans,
    :mod:`~sdt_pipeline.measure.spans`), refused as :func:`analyze_recording` refuses it.

    Parameters
    ----------
    rows : sequence of dict
        One row per frame slot, in order.
    recording : Recording
    experiment : Experiment
    error : str, keyword-only, optional
        Why measuring the rows failed (a :class:`RecordingError` is raised with it, naming the
        file).

    Returns
    -------
    DataFrame
        One row per frame (:data:`~sdt_pipeline.measure.frame.FRAME_COLUMNS`).

    Raises
    ------
    RecordingError
        As :func:`analyze_recording`.
    """
    if error is not None:
        message = error if error.startswith(str(recording.path)) else f"{recording.path}: {error}"
        raise RecordingError(message) from None
    df = _frame_table(list(rows), experiment.optics)
    if len(df) == 0:
        raise RecordingError(f"{recording.path}: no frames")
    _refuse_unmeasurable(df, recording)
    return run_frame_columns(df, recording)


def mark_outliers(frames_df: pd.DataFrame) -> pd.Series:
    """Which steady frames are ``outlier``: far from the rest of their speed.

    A steady, usable frame whose aspect ratio is further from the median of those frames than
    ``max(OUTLIER_NSIGMA × robust σ, OUTLIER_REL_FLOOR × median)``
    (:func:`~sdt_pipeline.physics.robust_sigma`, which the outliers do not widen). Nothing is
    flagged with fewer than three such frames (two cannot tell which is odd), nor when half
    of them or more would be (then the speed has no majority shape).

    Parameters
    ----------
    frames_df : DataFrame
        One recording's frames with ``aspect_ratio``, ``usable`` and ``steady``.

    Returns
    -------
    Series of bool
    """
    out = np.zeros(len(frames_df), bool)
    idx = np.nonzero(frames_df["usable"].to_numpy(bool) & frames_df["steady"].to_numpy(bool))[0]
    if idx.size >= 3:
        d = frames_df["aspect_ratio"].to_numpy(float)[idx]
        ref = float(np.median(d))
        tol = max(OUTLIER_NSIGMA * robust_sigma(d, centre=ref), OUTLIER_REL_FLOOR * abs(ref))
        far = np.abs(d - ref) > tol
        if 2 * int(far.sum()) < idx.size:
            out[idx[far]] = True
    return pd.Series(out, index=frames_df.index)


def mark_steady(frames_df: pd.DataFrame) -> pd.Series:
    """Which frames are past the transient that follows a change of speed.

    The reference is the median aspect ratio of the last half of the usable frames (at least
    the last :data:`STEADY_RUN`); the transient ends at the first of :data:`STEADY_RUN`
    consecutive frames inside the band ``max(STEADY_NSIGMA × robust σ, STEADY_REL_TOL ×
    reference)`` around it. With fewer than :data:`MIN_FRAMES` usable frames the robust σ of so
    short a tail is no noise estimate (a transient frame in it would widen the band), so the
    band is ``STEADY_REL_TOL × reference`` alone: 3 or 4 frames that agree within it are
    steady, and a transient before them is still told. When no run exists, no frame is steady;
    with fewer than :data:`STEADY_RUN` usable frames, all are.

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
    if idx.size < STEADY_RUN:
        steady[idx] = True  # too few frames to tell a transient (the speed: few_frames)
        return pd.Series(steady, index=frames_df.index)
    d = frames_df["aspect_ratio"].to_numpy(float)[idx]
    tail = d[min(d.size // 2, d.size - STEADY_RUN) :]
    ref = np.median(tail)
    tol = STEADY_REL_TOL * ref
    if idx.size >= MIN_FRAMES:
        tol = max(STEADY_NSIGMA * robust_sigma(tail, centre=ref), tol)
    inside = np.abs(d - ref) <= tol
    # the transient is the leading run before the first STEADY_RUN frames in a row in the band
    # (later isolated excursions are noise, and the medians downstream are robust to them)
    run = np.convolve(inside.astype(int), np.ones(STEADY_RUN, int), mode="valid") == STEADY_RUN
    if run.any():  # else no frame settled: none is steady (the speed is flagged not_steady)
        steady[idx[int(np.argmax(run)) :]] = True
    return pd.Series(steady, index=frames_df.index)
