"""A liquid drop's recording measured frame by frame: Γ(t), its plateau, equilibrium.

:func:`measure_drop_recording` measures every frame with
:func:`sdt_pipeline.drop.frame.measure_drop_frame` (a full-contour rotating
Young–Laplace fit, or the corrected Vonnegut value for long drops) and gives each frame its time
``time_s = start_s + frame / fps`` (:func:`recording_timing`). :func:`find_plateau` then decides
where Γ(t) reached its plateau and whether it did at all; :func:`finish_drop_recording` makes
a recording's table from its rows and refuses a recording in which the drop cannot be measured.

**The plateau rule** (equilibrium detection; dynamic interfacial tension relaxes, e.g. while a
surfactant adsorbs, and a drop also needs a moment to take its shape after a change of speed).
On the usable frames with a Γ, in order:

1. the reference is the median Γ of the last half; the band around it is
   ``max(PLATEAU_NSIGMA × σ, PLATEAU_REL_TOL × reference)``, σ the larger of the robust σ of
   the last half and the frames' median own error (a few frames' scatter can come out small by
   chance);
2. the plateau starts at the first of :data:`PLATEAU_RUN` consecutive frames inside the band
   (earlier frames are the transient: ``steady`` false);
3. the recording **equilibrated** unless the plateau frames still drift: a straight line
   through Γ(t) over the plateau (least squares, against time, or the frame index without a
   frame rate) changes by more than ``PLATEAU_REL_TOL`` of the reference from the plateau's
   first to its last frame *and* that change is not noise: its slope is significant against
   the line's residuals (two-sided p < :data:`PLATEAU_DRIFT_P`, t-distribution), or it exceeds
   :data:`PLATEAU_DRIFT_Z` times its error from the frame-to-frame noise (σ: the larger of the
   frames' median own error and the scatter of Γ's second differences, ``sqrt(mean(Δ²Γ²)/6)``,
   which a smooth relaxation hardly raises, whereas its curvature does raise the residuals
   about a line); or the plateau has fewer than :data:`MIN_PLATEAU_FRAMES` frames (reached, if
   at all, only at the very end).

Fewer than :data:`~sdt_pipeline.measure.shared.MIN_FRAMES` usable frames cannot show a
plateau: all are kept and the recording counts as equilibrated (its speed is flagged
``few_frames``). A recording that did not equilibrate is flagged ``not_equilibrated`` per rpm
and left out of the drop's Γ; its frames stay in ``frames.csv`` and in the report's Γ(t) plot.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.config import Experiment
from sdt_pipeline.drop.frame import (
    DROP_FLAG_COLUMNS,
    DROP_FRAME_COLUMNS,
    measure_drop_frame,
)
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.image import WallAxis
from sdt_pipeline.measure.frame import WALL_SEARCH_FRAMES, axis_offset_um
from sdt_pipeline.measure.relaxation import run_frame_columns
from sdt_pipeline.measure.shared import MIN_FRAMES, median_walls  # a bead's rules too
from sdt_pipeline.physics import omega_from_rpm, robust_sigma
from sdt_pipeline.recordings import VIDEO_SUFFIXES, FrameRead, Recording
from sdt_pipeline.recordings.run import video_fps

__all__ = [
    "DROP_ID_COLUMNS",
    "MIN_PLATEAU_FRAMES",
    "PLATEAU_DRIFT_P",
    "PLATEAU_DRIFT_Z",
    "PLATEAU_NSIGMA",
    "PLATEAU_REL_TOL",
    "PLATEAU_RUN",
    "Plateau",
    "RecordingTiming",
    "drop_frame_rows",
    "drop_recording_rows",
    "find_plateau",
    "finish_drop_recording",
    "finish_drop_rows",
    "lost_drop_frame_row",
    "measure_drop_recording",
    "recording_timing",
]

# The plateau rule (module docstring): band, run length, drift significance, shortest plateau.
PLATEAU_RUN, PLATEAU_NSIGMA, PLATEAU_REL_TOL = 2, 4.0, 2e-3
PLATEAU_DRIFT_P, PLATEAU_DRIFT_Z = 0.01, 5.0
MIN_PLATEAU_FRAMES = 3

#: Columns the recording adds before the frame's own (identification and time), and after it.
DROP_ID_COLUMNS = ["recording", "rpm", "omega_rad_s", "frame", "time_s", "start_s"]


@dataclass(frozen=True)
class RecordingTiming:
    """When the frames of a recording were taken.

    Attributes
    ----------
    fps : float or None
        Frames per second: ``[optics] fps`` when set (the acquisition rate: high-speed cameras
        often store a slower playback rate in their videos), else a video's own rate; None for
        image folders and stacks without ``[optics] fps``.
    start_s : float or None
        Time of the first frame on the experiment's clock (``[videos] "name" = {rpm = ...,
        start_s = ...}``); None: unknown, the frames' times count from the recording's start.
    source : str
        Where ``fps`` came from: ``"[optics] fps"``, ``"video"``, ``"run"`` (a segment of a
        run: its rate and start) or ``"none"``.
    """

    fps: float | None
    start_s: float | None
    source: str

    def times_s(self, n_frames: int) -> np.ndarray:
        """``start_s + frame / fps`` for frames ``0 .. n_frames - 1`` (nan without a rate)."""
        frame = np.arange(n_frames, dtype=float)
        if self.fps is None:
            return np.full(n_frames, math.nan)
        return (self.start_s or 0.0) + frame / self.fps


def recording_timing(recording: Recording, experiment: Experiment) -> RecordingTiming:
    """The frame rate and start time of one recording (see :class:`RecordingTiming`)."""
    path = Path(recording.path)
    if recording.run is not None:  # a segment of a run: the run's clock
        return RecordingTiming(recording.run.fps, recording.run.start_s, "run")
    starts = experiment.start_times_s
    start = starts.get(path.name, starts.get(recording.name))
    if experiment.optics.fps is not None:
        return RecordingTiming(experiment.optics.fps, start, "[optics] fps")
    if path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES:
        fps = video_fps(path)
        if fps is not None:
            return RecordingTiming(fps, start, "video")
    return RecordingTiming(None, start, "none")


@dataclass(frozen=True)
class Plateau:
    """Where Γ(t) of one recording reached its plateau (see the module docstring).

    Attributes
    ----------
    steady : ndarray of bool
        Per frame: inside the plateau (and usable).
    equilibrated : bool
        Whether the recording reached a plateau that no longer drifts.
    start_frame : int
        Index of the plateau's first frame (-1 when no frame is usable).
    drift_rel : float
        Change of the plateau's straight line from its first to its last frame, over the
        reference (nan below 3 plateau frames).
    drift_p : float
        Two-sided p-value of that slope.
    reason : str
        Why the recording did not equilibrate ("" when it did).
    """

    steady: np.ndarray
    equilibrated: bool
    start_frame: int
    drift_rel: float
    drift_p: float
    reason: str


@dataclass(frozen=True)
class _Drift:
    """The plateau's straight line: its change over the plateau relative to the reference, its
    slope's p against the residuals, and that change over its error from the frame noise."""

    rel: float
    p: float
    z: float

    @property
    def drifting(self) -> bool:
        """The rule's step 3 (module docstring)."""
        big = math.isfinite(self.rel) and abs(self.rel) > PLATEAU_REL_TOL
        return big and (self.p < PLATEAU_DRIFT_P or self.z > PLATEAU_DRIFT_Z)


def _drift(x: np.ndarray, y: np.ndarray, ref: float, own_sigma: float) -> _Drift:
    """The plateau's line through ``(x, y)`` (see :class:`_Drift`)."""
    from scipy import special  # lazy: see solver.law_table; scipy.stats: slower still

    if x.size < 3 or np.ptp(x) <= 0:
        return _Drift(math.nan, math.nan, math.nan)
    xm = x.mean()
    sxx = float(np.sum((x - xm) ** 2))
    slope = float(np.sum((x - xm) * (y - y.mean())) / sxx)
    change = slope * float(np.ptp(x))
    resid = y - y.mean() - slope * (x - xm)
    s2 = float(np.sum(resid**2) / (x.size - 2))
    p = 0.0 if slope != 0 else 1.0
    if s2 > 0:
        p = float(2.0 * special.stdtr(x.size - 2, -abs(slope) / math.sqrt(s2 / sxx)))  # t.sf
    noise = max(math.sqrt(float(np.mean(np.diff(y, 2) ** 2)) / 6.0), own_sigma)
    z = abs(change) / (noise * float(np.ptp(x)) / math.sqrt(sxx)) if noise > 0 else math.inf
    return _Drift(change / ref, p, z)


def find_plateau(
    gamma: np.ndarray,
    usable: np.ndarray,
    *,
    time_s: np.ndarray | None = None,
    gamma_err: np.ndarray | None = None,
) -> Plateau:
    """Where Γ(t) reached a plateau, and whether it is one (the rule of the module docstring).

    Parameters
    ----------
    gamma : ndarray
        Γ per frame, in frame order (any unit; nan where not measured).
    usable : ndarray of bool
        Frames that give a shape.
    time_s : ndarray, keyword-only, optional
        Per frame; the drift is measured against it when finite, else against the frame index.
    gamma_err : ndarray, keyword-only, optional
        Per frame, Γ's own 1-sigma error (a floor of the band's σ).

    Returns
    -------
    Plateau
    """
    gamma = np.asarray(gamma, dtype=float)
    good = np.asarray(usable, bool) & np.isfinite(gamma)
    steady = np.zeros(gamma.size, bool)
    idx = np.nonzero(good)[0]
    if idx.size == 0:
        return Plateau(steady, False, -1, math.nan, math.nan, "no frame with a Γ")
    if idx.size < MIN_FRAMES:  # too few frames to tell a transient or a drift
        steady[idx] = True
        return Plateau(steady, True, int(idx[0]), math.nan, math.nan, "")
    g = gamma[idx]
    tail = g[g.size // 2 :]
    ref = float(np.median(tail))
    own = 0.0
    if gamma_err is not None and np.isfinite(np.asarray(gamma_err, float)[idx]).any():
        own = float(np.nanmedian(np.asarray(gamma_err, float)[idx]))
    sigma = max(robust_sigma(tail, centre=ref), own)
    tol = max(PLATEAU_NSIGMA * sigma, PLATEAU_REL_TOL * abs(ref))
    inside = np.abs(g - ref) <= tol
    run = np.convolve(inside.astype(int), np.ones(PLATEAU_RUN, int), "valid") == PLATEAU_RUN
    first = int(np.argmax(run)) if run.any() else g.size - 1
    steady[idx[first:]] = True
    x = idx[first:].astype(float)
    if time_s is not None and np.all(np.isfinite(np.asarray(time_s, float)[idx[first:]])):
        x = np.asarray(time_s, float)[idx[first:]]
    drift = _drift(x, g[first:], ref, own)
    reason = ""
    if g.size - first < MIN_PLATEAU_FRAMES:
        reason = f"Γ settled only in the last {g.size - first} frame(s)"
    elif drift.drifting:
        reason = (
            f"Γ still drifting by {100 * drift.rel:+.2f} % over the plateau (p = {drift.p:.2g},"
            f" {drift.z:.1f} times the frame noise)"
        )
    return Plateau(steady, not reason, int(idx[first]), drift.rel, drift.p, reason)


def _unmeasured_row(word: str, reason: str = "") -> dict:
    """The row of a frame lost by the reader or left out by ``skip_frames``: no drop, its flag."""
    return {"usable": False, word: True, "flags": word, "read_error": reason}


def _offsets_from_axis(rows: list[dict], walls, experiment: Experiment) -> None:
    """Every measured frame's offset from the recording's median axis (as for beads), and
    ``no_axis`` when no frame saw the walls; the ``flags`` cell follows."""
    for row in rows:
        if "no_axis" not in row or not row.get("usable", False):
            continue
        row["no_axis"] = walls is None
        if walls is not None and np.isfinite(row["centroid_row_px"]):
            centre = (row["centroid_row_px"], row["centroid_col_px"])
            angle = np.radians(row["axis_angle_deg"])
            row["offset_um"] = axis_offset_um(centre, walls, angle, experiment.optics)
        row["flags"] = flags.join(k for k in DROP_FLAG_COLUMNS if row.get(k))


def measure_drop_recording(
    frames: Iterable[np.ndarray | FrameRead],
    *,
    experiment: Experiment,
    rpm: float,
    name: str = "",
    timing: RecordingTiming | None = None,
) -> pd.DataFrame:
    """Measure every frame of a drop's recording, give it its time, mark the plateau.

    Parameters
    ----------
    frames : iterable of ndarray or FrameRead
        The recording's 2-D ``(row, col)`` frames (streamed: they are not kept), or the frame
        slots of :func:`~sdt_pipeline.recordings.iter_frames` (a lost frame is a row flagged
        ``unreadable`` or ``missing``; ``experiment.skip_frames`` rows are flagged ``skipped``).
    experiment : Experiment, keyword-only
        The drop's settings (optics, imaging, densities, capillary).
    rpm : float, keyword-only
    name : str, keyword-only
        Recording name for the ``recording`` column.
    timing : RecordingTiming, keyword-only, optional
        Frame rate and start time; default: no rate, no start (``time_s`` nan).

    Returns
    -------
    DataFrame
        One row per frame: :data:`DROP_ID_COLUMNS`, the frame's own
        (:data:`~sdt_pipeline.drop.frame.DROP_FRAME_COLUMNS`), ``read_error`` (why a
        lost frame was lost), then ``steady`` (on the plateau) and ``equilibrated`` (the
        recording's verdict).
    """
    rows = list(drop_frame_rows(frames, experiment=experiment, rpm=rpm, name=name))
    return finish_drop_rows(rows, experiment=experiment, timing=timing)


def drop_frame_rows(
    frames: Iterable[np.ndarray | FrameRead],
    *,
    experiment: Experiment,
    rpm: float,
    name: str = "",
    walls: WallAxis | None = None,
) -> Iterator[dict]:
    """The rows of a drop's frames in order, as :func:`measure_drop_recording` measures them
    (also in spans of frames: :mod:`sdt_pipeline.measure.spans`); ``walls`` is the recording's
    capillary axis for the frames after the first ones (found from them when among
    ``frames``)."""
    optics, sample = experiment.optics, experiment.sample
    omega = float(omega_from_rpm(rpm))
    head: list[dict] = []
    for i, item in enumerate(frames):
        read = item if isinstance(item, FrameRead) else FrameRead(i, item)
        # as for beads: the first frames search the walls, the others get their median
        searching = read.index < WALL_SEARCH_FRAMES
        if read.image is None:
            row = _unmeasured_row(read.loss or "unreadable", read.reason or "")
        elif experiment.skip_frames and read.index in experiment.skip_frames:
            row = _unmeasured_row("skipped")
        else:
            row = measure_drop_frame(
                read.image,
                optics=optics,
                imaging=optics.imaging,
                omega_rad_s=omega,
                delta_rho_kg_m3=sample.delta_rho_kg_m3,
                walls=None if searching else walls,
                find_axis=searching,
                capillary_diameter_mm=sample.capillary_diameter_mm,
            )
            if searching:
                head.append(row)
                walls = median_walls([r for r in head if "wall_row_px" in r])
        ident = {"recording": name, "rpm": float(rpm), "omega_rad_s": omega, "frame": read.index}
        yield {**ident, "read_error": "", **row}


def drop_recording_rows(
    frames: Iterable[FrameRead], recording: Recording, experiment: Experiment, walls
) -> Iterator[dict]:
    """A drop's rows of ``frames`` (the drop kind's ``frame_rows``: :mod:`sdt_pipeline.kinds`)."""
    return drop_frame_rows(
        frames, experiment=experiment, rpm=recording.rpm, name=recording.name, walls=walls
    )


def lost_drop_frame_row(ident: dict, frame: int, reason: str) -> dict:
    """The row of a drop's frame a truncated video lost, as a one-pass read makes it."""
    lost = {"usable": False, "missing": True, "flags": "missing", "read_error": reason}
    return {**ident, "frame": frame, **lost}


def finish_drop_rows(
    rows: list[dict], *, experiment: Experiment, timing: RecordingTiming | None = None
) -> pd.DataFrame:
    """The recording-wide pass of :func:`measure_drop_recording` on its rows (in order): the
    offsets from the median axis, the table, the frames' times and the plateau."""
    timing = timing or RecordingTiming(None, None, "none")
    _offsets_from_axis(rows, median_walls([r for r in rows if "wall_row_px" in r]), experiment)
    df = pd.DataFrame(rows, columns=[*DROP_ID_COLUMNS, *DROP_FRAME_COLUMNS, "read_error"])
    if df.empty:
        return df
    # unmeasured rows (lost, skipped) carry only their own flag
    booleans = ["usable", *DROP_FLAG_COLUMNS]
    df[booleans] = df[booleans].fillna(False).astype(bool)
    df["time_s"] = timing.times_s(int(df["frame"].max()) + 1)[df["frame"].to_numpy(int)]
    df["start_s"] = math.nan if timing.start_s is None else float(timing.start_s)
    plateau = find_plateau(
        df["Gamma_mN_m"].to_numpy(float),
        frame_usable(df),
        time_s=df["time_s"].to_numpy(float),
        # the frames' statistical errors: the edge's part is common to them (no scatter)
        gamma_err=df[_STAT_ERR if _STAT_ERR in df.columns else "Gamma_err_mN_m"].to_numpy(float),
    )
    df["steady"] = plateau.steady
    df["equilibrated"] = plateau.equilibrated
    return df


_STAT_ERR = "Gamma_stat_err_mN_m"


def frame_usable(df: pd.DataFrame) -> np.ndarray:
    """Per frame: gives a Γ (its ``usable`` column when the frame analysis writes one, else no
    flag of :data:`sdt_pipeline.flags.DROP_UNUSABLE_FRAME_FLAGS`)."""
    if "usable" in df.columns:
        return df["usable"].to_numpy(bool)
    bad = set(flags.DROP_UNUSABLE_FRAME_FLAGS)
    return np.array([not (set(flags.split(c)) & bad) for c in df["flags"]], bool)


def finish_drop_recording(
    rows: Iterable[dict], recording: Recording, experiment: Experiment, error: str | None = None
) -> pd.DataFrame:
    """A drop recording's frame table from its rows (:func:`drop_frame_rows`, in one pass or
    in spans); ``error`` why reading the recording stopped (None: it did not).

    Raises
    ------
    RecordingError
        The recording could not be read (``error``), it has no frames, or no frame in which
        the drop could be measured (the message names the file and the commonest reason).
    """
    if error is not None:  # a drop's Γ(t) needs the whole recording: it is skipped
        raise RecordingError(error)
    rows = list(rows)
    df = finish_drop_rows(
        rows, experiment=experiment, timing=recording_timing(recording, experiment)
    )
    if df.empty:
        raise RecordingError(f"{recording.path}: no frames")
    usable = frame_usable(df)
    if not usable.any():
        words = [w for cell in df["flags"] for w in flags.split(cell)]
        common = max(set(words), key=words.count) if words else "no drop found"
        raise RecordingError(
            f"{recording.path}: the drop could not be measured in any frame ({common} in "
            f"{words.count(common) if words else len(df)} of {len(df)} frames)"
            + (_imaging_fix(df, experiment) if common == "imaging_mismatch" else "")
        )
    return run_frame_columns(df, recording)


def _imaging_fix(df: pd.DataFrame, experiment: Experiment) -> str:
    """The key to change when the frames contradict ``[optics] imaging``."""
    seen = df.loc[df["imaging_mismatch"].astype(bool), "imaging_detected"].astype(str)
    seen = seen[seen != ""]
    said = experiment.optics.imaging
    if seen.empty:
        return f': the frames contradict [optics] imaging = "{said}"'
    detected = seen.mode().iloc[0]
    return (
        f': the frames show {detected} imaging, not [optics] imaging = "{said}"; '
        f'set [optics] imaging = "{detected}"'
    )
