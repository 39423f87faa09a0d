"""A recording measured in spans of frames, so that several processes can share a long one.

Measuring a recording in one pass (:func:`~sdt_pipeline.measure.recording.measure_recording`)
and in spans give the same rows: each frame's measurement depends on its own pixels and on the
capillary axis, which only the first :data:`HEAD_FRAMES` frames search (the capillary does not
move; later frames get the median of what they found). So the *head* is measured first
(:func:`measure_head`): it gives the axis, and, when the recording's later frames can be read
directly (:func:`~sdt_pipeline.recordings.ranges.frame_ranges`), how to read them; the rest is
then cut into spans (:func:`split_spans`) measured in any order or at once
(:func:`measure_span`), and :func:`merge_spans` puts the rows back in order, with the frames
a truncated video lost accounted for as a one-pass read accounts for them. A recording that
cannot be read in ranges is measured whole by :func:`measure_head`.

This module imports no pandas and no scipy (a liquid drop's analysis does, when asked for:
each kind's frame steps are looked up in :data:`sdt_pipeline.kinds.KINDS`): process-pool
workers that run it start quickly.
Its functions take and return plain, picklable data.
"""

from __future__ import annotations

import contextlib
import itertools
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sdt_pipeline.config import Experiment, FrameSkip, Optics
from sdt_pipeline.errors import SDTError
from sdt_pipeline.image import WallAxis
from sdt_pipeline.kinds import kind_of
from sdt_pipeline.measure.frame import (
    WALL_SEARCH_FRAMES,
    blank_frame_row,
    frame_walls,
    measure_frame,
)
from sdt_pipeline.measure.shared import median_walls
from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.recordings import FrameRead, Recording, iter_frames, iter_frames_ahead
from sdt_pipeline.recordings.ahead import read_ahead
from sdt_pipeline.recordings.formats import truncated_reason
from sdt_pipeline.recordings.ranges import FrameRanges, frame_ranges, iter_range

__all__ = [
    "HEAD_FRAMES",
    "MIN_SPAN_FRAMES",
    "Span",
    "SpanRows",
    "bead_frame_rows",
    "frame_row",
    "head_axis",
    "lost_bead_frame_row",
    "measure_frame_rows",
    "measure_head",
    "measure_span",
    "measure_whole",
    "merge_spans",
    "one_opencv_thread",
    "recording_rows",
    "split_spans",
]

#: The head of a recording: the frames that search the capillary walls.
HEAD_FRAMES = WALL_SEARCH_FRAMES
#: Spans shorter than this are not worth a task of their own (seeking, task overhead).
MIN_SPAN_FRAMES = 16


@dataclass(frozen=True)
class Span:
    """Frames ``start`` to ``stop`` (None: to the end) of a recording, to measure with the
    recording's capillary axis ``walls``, read as ``ranges`` says."""

    start: int
    stop: int | None
    walls: WallAxis | None
    ranges: FrameRanges


@dataclass(frozen=True)
class SpanRows:
    """The rows of a span of frames (one per frame slot read, in order).

    Attributes
    ----------
    rows : tuple[dict, ...]
        Frame-table rows (identification columns included, the recording-wide pass not yet
        done).
    end : int
        The index after the last frame slot read (a video that ended early: where it ended).
    walls : WallAxis or None
        The head's capillary axis, for the later frames.
    ranges : FrameRanges or None
        The head's: how to read the rest in spans (None: ``rows`` is the whole recording).
    error : str or None
        Why the recording cannot be measured (an :class:`SDTError`'s message), or the
        description of an unexpected error (``unexpected``).
    unexpected : bool
        ``error`` is not an :class:`SDTError` (a bug to report).
    warnings : tuple[str, ...]
        The Python warnings raised meanwhile (``Category: message``).
    """

    rows: tuple[dict, ...] = ()
    end: int = 0
    walls: WallAxis | None = None
    ranges: FrameRanges | None = None
    error: str | None = None
    unexpected: bool = False
    warnings: tuple[str, ...] = ()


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


def frame_row(
    read: FrameRead,
    *,
    optics: Optics,
    capillary_diameter_mm: float | None,
    skip_frames: FrameSkip | None,
    walls: WallAxis | None,
) -> dict:
    """One frame slot's measured row: lost, skipped, or measured (the head's frames search the
    walls themselves, later ones get the recording's ``walls``)."""
    searching = read.index < HEAD_FRAMES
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
    return row


def measure_frame_rows(
    frames: Iterable[np.ndarray | FrameRead],
    *,
    optics: Optics,
    rpm: float,
    name: str = "",
    capillary_diameter_mm: float | None = None,
    skip_frames: FrameSkip | None = None,
    walls: WallAxis | None = None,
) -> Iterator[dict]:
    """The rows of ``frames`` in order (the capillary axis updated over the head's frames).

    ``walls`` is the recording's axis for frames after the head (found from the head when the
    head is among ``frames``).
    """
    omega = float(omega_from_rpm(rpm))
    head: list[dict] = []
    for i, item in enumerate(frames):
        read = item if isinstance(item, FrameRead) else FrameRead(i, item)
        row = frame_row(
            read,
            optics=optics,
            capillary_diameter_mm=capillary_diameter_mm,
            skip_frames=skip_frames,
            walls=walls,
        )
        if read.index < HEAD_FRAMES:
            head.append(row)
            walls = median_walls(head)
        row.update(recording=name, rpm=float(rpm), omega_rad_s=omega, frame=read.index)
        yield row


def bead_frame_rows(
    frames: Iterable[FrameRead], recording: Recording, experiment: Experiment, walls
) -> Iterator[dict]:
    """A bead's rows of ``frames`` (the bead kind's ``frame_rows``: :mod:`sdt_pipeline.kinds`)."""
    return measure_frame_rows(
        frames,
        optics=experiment.optics,
        rpm=recording.rpm,
        name=recording.name,
        capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
        skip_frames=experiment.skip_frames,
        walls=walls,
    )


def recording_rows(
    frames: Iterable[FrameRead], recording: Recording, experiment: Experiment, walls
) -> Iterator[dict]:
    """The rows of ``frames`` (lazily, in order) as the sample's kind measures them
    (``experiment.kind``: :data:`sdt_pipeline.kinds.KINDS`), ``walls`` the capillary axis for
    the frames after the head. A kind's frame modules are imported when first used: a bead's
    worker never loads a drop's (scipy)."""
    return kind_of(experiment.kind).frame_rows(frames, recording, experiment, walls)


def _captured(measure, *args) -> SpanRows:
    """``measure(*args)`` with the Python warnings it raised and its error caught."""
    with warnings.catch_warnings(record=True) as caught:
        try:
            result = measure(*args)
        except SDTError as exc:
            result = SpanRows(error=str(exc))
        except Exception as exc:  # a batch must survive one odd file: said, not raised
            result = SpanRows(error=f"{type(exc).__name__} ({exc})", unexpected=True)
    if not caught:
        return result
    found = tuple(f"{w.category.__name__}: {w.message}" for w in caught)
    return SpanRows(
        result.rows, result.end, result.walls, result.ranges, result.error, result.unexpected, found
    )


def measure_head(recording: Recording, experiment: Experiment, *, split: bool = True) -> SpanRows:
    """The head of a recording (its first :data:`HEAD_FRAMES` frame slots) and its capillary
    axis; with ``split``, when the recording can be read in ranges, how (``ranges``); else the
    whole recording (in one pass, decoding ahead in a thread).

    Errors are returned (``error``), not raised; so are the Python warnings.
    """
    return _captured(_measure_head, recording, experiment, split)


def _slice_reads(recording: Recording) -> Iterator[FrameRead]:
    """The frame slots of a run's segment (``recording.run``), read directly where the file
    allows it (as a full read reads them), numbered from 0 as a recording of its own."""
    piece = recording.run
    first, stop = piece.first_frame, piece.stop_frame
    probe = iter_frames(recording.path, native=True)
    try:
        head = list(itertools.islice(probe, HEAD_FRAMES))
    finally:
        probe.close()
    ranges = frame_ranges(recording.path, head)
    if ranges is not None:
        reads = read_ahead(iter_range(ranges, first, stop, native=True))
    else:
        reads = itertools.islice(iter_frames_ahead(recording.path, native=True), first, stop)
    try:
        for read in reads:
            yield FrameRead(read.index - first, read.image, read.loss, read.reason)
    finally:
        close = getattr(reads, "close", None)
        if close is not None:
            close()


def _measure_slice(recording: Recording, experiment: Experiment) -> SpanRows:
    """A run's segment in one pass; its rows carry the file's frame numbers."""
    reads = _slice_reads(recording)
    try:
        rows = list(recording_rows(reads, recording, experiment, None))
    finally:
        reads.close()
    for row in rows:
        row["frame"] += recording.run.first_frame
    return SpanRows(tuple(rows), len(rows), head_axis(rows[:HEAD_FRAMES]))


def _measure_head(recording: Recording, experiment: Experiment, split: bool) -> SpanRows:
    if recording.run is not None:
        return _measure_slice(recording, experiment)
    frames = iter_frames_ahead(recording.path, native=True)
    try:
        head_reads = list(itertools.islice(frames, HEAD_FRAMES))
        head = list(recording_rows(head_reads, recording, experiment, None))
        ranges = frame_ranges(recording.path, head_reads) if split else None
        if ranges is not None:
            return SpanRows(tuple(head), len(head), head_axis(head), ranges)
        rest = list(recording_rows(frames, recording, experiment, head_axis(head)))
    finally:
        frames.close()
    rows = (*head, *rest)
    return SpanRows(rows, len(rows), head_axis(head))


def head_axis(head: Sequence[dict]) -> WallAxis | None:
    """The capillary axis the head's frames found (the frames measured: a drop's lost and
    skipped rows carry no wall columns)."""
    return median_walls([r for r in head if "wall_row_px" in r])


def measure_whole(recording: Recording, experiment: Experiment) -> tuple[dict, ...]:
    """The rows of every frame of a recording, in one pass (decoding ahead in a thread);
    errors raised."""
    return _measure_head(recording, experiment, False).rows


def measure_span(recording: Recording, experiment: Experiment, span: Span) -> SpanRows:
    """The rows of one span of a recording (errors and warnings returned, as
    :func:`measure_head`)."""
    return _captured(_measure_span, recording, experiment, span)


def _measure_span(recording: Recording, experiment: Experiment, span: Span) -> SpanRows:
    frames = read_ahead(iter_range(span.ranges, span.start, span.stop, native=True))
    try:
        rows = tuple(recording_rows(frames, recording, experiment, span.walls))
    finally:
        frames.close()
    return SpanRows(rows, span.start + len(rows))


@contextlib.contextmanager
def one_opencv_thread() -> Iterator[None]:
    """The frame stage in this process: one thread for OpenCV's own loops meanwhile (the
    decoding thread and the measuring one keep the cores busy; OpenCV's pool would wait on
    them spinning: ~2 ms more of decoding per 2600x1950 frame on two cores)."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def split_spans(ranges: FrameRanges, start: int, n_spans: int) -> list[tuple[int, int | None]]:
    """Cut frames ``start`` .. the end into about ``n_spans`` spans of at least
    :data:`MIN_SPAN_FRAMES` frames; the last runs to the end (a video may hold more frames
    than its header says)."""
    n = ranges.n_slots - start
    count = max(1, min(n_spans, n // MIN_SPAN_FRAMES))
    edges = [start + (n * k) // count for k in range(count)]
    return [(a, b) for a, b in zip(edges, [*edges[1:], None], strict=True)]


def merge_spans(
    head: SpanRows, spans: Sequence[tuple[Span, SpanRows]], experiment: Experiment
) -> list[dict]:
    """The rows of a recording from its head and its spans (in order), as one pass gives them.

    Where a video stops decoding before the end of a span (truncated or damaged), a one-pass
    read stops there and counts every later frame its header announced as ``missing``: the
    rows from that frame on are such lost-frame rows (as the sample's kind makes them).
    """
    rows = list(head.rows)
    end = head.end
    announced = head.ranges.n_slots
    for span, result in spans:
        rows.extend(result.rows)
        end = result.end
        if end < (span.stop if span.stop is not None else announced):
            break  # decoding stopped here
    first = head.rows[0]
    ident = {k: first[k] for k in ("recording", "rpm", "omega_rad_s")}
    lost_row = kind_of(experiment.kind).lost_frame_row
    for i in range(end, announced):
        reason = truncated_reason(head.ranges.path, decoded=end, announced=announced, frame=i)
        rows.append(lost_row(ident, i, reason))
    return rows


def lost_bead_frame_row(ident: dict, frame: int, reason: str) -> dict:
    """The row of a bead's frame a truncated video lost, as a one-pass read makes it."""
    row = blank_frame_row("missing")
    row["read_error"] = reason
    row.update(ident, frame=frame)
    return row
