"""A run (one recording with speed steps) as one :class:`~sdt_pipeline.recordings.Recording`
per segment: a slice of the file's frames at one speed, which the frame stage, the aggregation
and the fit take as they take a recording of its own.

Frame ``k`` of the video is at log time ``start_s + k / fps`` (``[optics] fps``, else the
video's own rate). The log must cover the video (within one sampling interval at either end).
The slice of a segment holds the frames after the previous segment's last sample up to its own
last one (the first slice from the video's first frame, the last to its end), so every frame
is measured once; the frames before the segment's first sample at its speed (during the step or
the ramp into it) are never steady (:mod:`sdt_pipeline.measure.relaxation`). A segment with
fewer than :data:`MIN_SEGMENT_FRAMES` frames at its speed cannot settle: it is a problem that
names the log and the segment, and the other segments are analysed. A segment below
:data:`AT_REST_RPM` is the capillary at rest (before the first speed, after the last): not a
speed, its frames are not measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdt_pipeline.config import Experiment
from sdt_pipeline.config.run import RunSource
from sdt_pipeline.errors import ConfigError, RecordingError, RunLogError
from sdt_pipeline.recordings.instrument_log import InstrumentLog, Segment, find_segments, run_log
from sdt_pipeline.recordings.readers import VIDEO_SUFFIXES, announced_frames

__all__ = ["AT_REST_RPM", "MIN_SEGMENT_FRAMES", "RunSlice", "run_of", "run_slices", "video_fps"]

#: Frames a segment needs at its speed to settle and leave enough steady frames.
MIN_SEGMENT_FRAMES = 8
#: A segment below this rpm is the capillary at rest, not a speed: its frames are not measured.
AT_REST_RPM = 100.0


@dataclass(frozen=True)
class RunSlice:
    """The frames of one segment of a run (a recording's ``run``).

    Attributes
    ----------
    segment : Segment
        The speed, its time span and spread, the speed before it.
    first_frame, stop_frame : int
        The file's frames ``first_frame <= k < stop_frame``.
    start_s : float
        Log time of the file's frame 0 (``[videos] ... start_s``).
    fps : float
        Frames per second.
    log : InstrumentLog
        The run's log (per-frame rpm and temperature).
    step_seen : bool
        The step into the segment is inside the video (its relaxation can be measured).
    """

    segment: Segment
    first_frame: int
    stop_frame: int
    start_s: float
    fps: float
    log: InstrumentLog
    step_seen: bool

    def times_s(self, frames: np.ndarray) -> np.ndarray:
        """Log time of the file's frames ``frames``."""
        return self.start_s + np.asarray(frames, float) / self.fps


def video_fps(path: Path) -> float | None:
    """The frame rate a video's container declares, or None."""
    import cv2

    capture = cv2.VideoCapture(str(path))
    try:
        fps = float(capture.get(cv2.CAP_PROP_FPS)) if capture.isOpened() else 0.0
    finally:
        capture.release()
    return fps if math.isfinite(fps) and fps > 0 else None


def run_of(path: Path, experiment: Experiment) -> RunSource | None:
    """The run entry of ``[videos]`` naming this recording (file name or stem), or None."""
    runs = experiment.runs
    return runs.get(path.name, runs.get(path.stem if path.is_file() else path.name))


def _frame_rate(path: Path, run: RunSource, experiment: Experiment) -> float:
    if experiment.optics.fps is not None:
        return experiment.optics.fps
    fps = video_fps(path) if path.suffix.lower() in VIDEO_SUFFIXES else None
    if fps is None:
        raise RecordingError(
            f"{run.where}: a run needs its frame rate and {path.name} declares none: set "
            "[optics] fps"
        )
    return fps


def _check_cover(log: InstrumentLog, run: RunSource, video: tuple[float, float], n: int, fps):
    """The log must cover the video's time span (within a sampling interval)."""
    first, last = log.time_s[0], log.time_s[-1]
    tol = log.interval_s
    late = not log.stepwise and video[1] > last + tol
    if video[0] < first - (0 if log.stepwise else tol) or late:
        raise RunLogError(
            f"{run.where}: the log ({log.source}) covers {first:g} to {last:g} s but the video "
            f"spans {video[0]:g} to {video[1]:g} s on its clock ({n} frames at {fps:g} fps "
            f"from start_s = {run.start_s:g}); correct start_s, [optics] fps or the log"
        )


def _bounds(times: np.ndarray, seg: Segment, prev_end: float | None, stepwise: bool):
    """The slice ``[lo, hi)`` of a segment and how many of its frames are at its speed."""
    lo = 0 if prev_end is None else int(np.searchsorted(times, prev_end, side="right"))
    if stepwise:
        lo = int(np.searchsorted(times, seg.start_s, side="left")) if prev_end is not None else 0
        hi = int(np.searchsorted(times, seg.end_s, side="left"))
    else:
        hi = int(np.searchsorted(times, seg.end_s, side="right"))
    at_speed = int(np.count_nonzero(times[lo:hi] >= seg.start_s))
    return lo, hi, at_speed


def run_slices(path: Path, run: RunSource, experiment: Experiment):
    """The segments of a run as slices of its frames, and the problems met.

    Returns
    -------
    list of (Segment name suffix, RunSlice), list of RecordingError
        The slices in time order; a segment too short to settle is a problem.

    Raises
    ------
    RunLogError
        The log cannot be read, does not cover the video or has no segment at one speed.
    RecordingError
        No frame rate, no frames.
    """
    try:
        log = run_log(run, experiment.log_format)
    except ConfigError as exc:
        raise RunLogError(str(exc)) from None
    n = announced_frames(path)
    if not n:
        raise RecordingError(f"{path}: no frames (the run of {run.where})")
    fps = _frame_rate(path, run, experiment)
    times = run.start_s + np.arange(n) / fps
    _check_cover(log, run, (float(times[0]), float(times[-1])), n, fps)
    segments = [s for s in find_segments(log) if s.end_s >= times[0] and s.start_s <= times[-1]]
    if not segments:
        raise RunLogError(f"{run.where}: no segment at one speed in {log.source}")
    slices, problems, prev_end = [], [], None
    for k, seg in enumerate(segments):
        lo, hi, at_speed = _bounds(times, seg, prev_end, log.stepwise)
        if k == len(segments) - 1:
            hi = n
        prev_end = seg.end_s
        if seg.rpm < AT_REST_RPM or at_speed == 0:
            continue  # at rest, or none of its frames in the video
        if at_speed < MIN_SEGMENT_FRAMES:
            problems.append(
                RecordingError(
                    f"{run.where}: segment {seg.index} ({seg.start_s:g} to {seg.end_s:g} s at "
                    f"{seg.rpm:g} rpm in {log.source}) has {at_speed} frames at its speed, too "
                    f"few to settle (at least {MIN_SEGMENT_FRAMES}): left out"
                )
            )
            continue
        seen = seg.previous_rpm is not None and seg.start_s >= times[0]
        slices.append(RunSlice(seg, lo, hi, run.start_s, fps, log, seen))
    return slices, problems
