"""Several recordings, or parts of a long one, decoded at once and measured by one thread.

Why: decoding a frame costs more than measuring it (FFmpeg: 12-15 ms of CPU for a 2600x1950
colour MJPG frame with its channel taken out; the measurement about 10 ms), so with one
decoding thread the measuring thread waits for frames about 40 % of the time. Here ``streams``
parts of the work are decoded at once, each by a thread of its own (native code, which
releases the GIL), and the calling thread measures their frames in turn. The measurements
interleave in one thread rather than running in threads of their own: those would only
contend for the GIL.

The work is planned as one sequence (:func:`plan_streams`): the recordings' frame slots end to
end, cut into ``streams`` equal parts. A cut inside a recording splits it in two. Its *head
part* reads from frame 0; its first :data:`~sdt_pipeline.measure.spans.HEAD_FRAMES` frames find
the capillary axis, and :func:`~sdt_pipeline.recordings.ranges.frame_ranges` says how the later
frames can be read. Its *tail part* then reads from the cut on (one seek) with that axis. The
rows are those of one pass: the spans of :mod:`~sdt_pipeline.measure.spans` guarantee it, and
:func:`~sdt_pipeline.measure.spans.merge_spans` joins the parts. A recording that cannot be
read in ranges, or whose video ends before the cut, is measured whole by its head part (what
its tail part read is dropped).

Errors and Python warnings are returned per recording, as
:func:`~sdt_pipeline.measure.spans.measure_head` returns them; the warnings a decoding thread
raises are counted for the recording being measured at that moment.
"""

from __future__ import annotations

import bisect
import itertools
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from sdt_pipeline.config import Experiment
from sdt_pipeline.errors import SDTError
from sdt_pipeline.measure.spans import (
    HEAD_FRAMES,
    Span,
    SpanRows,
    head_axis,
    merge_spans,
    recording_rows,
)
from sdt_pipeline.recordings import FrameRead, Recording, announced_frames, iter_frames
from sdt_pipeline.recordings.ahead import read_ahead
from sdt_pipeline.recordings.ranges import frame_ranges, iter_range

__all__ = ["MIN_PART_FRAMES", "STREAMS", "Part", "measure_streams", "plan_streams"]

#: Parts decoded at once: two keep the measuring thread fed (one decoding thread costs about
#: 1.4 times the measurement per frame); more would only hold more frames in memory.
STREAMS = 2
#: A recording is cut only where both of its parts have at least this many frame slots: a
#: tail part starts with a seek (OpenCV's FFmpeg backend decodes some 16 frames before the one
#: sought, ~0.2 s at 2600x1950), which its frames must outweigh; it also keeps every cut well
#: past the head's frames.
MIN_PART_FRAMES = 32


@dataclass(frozen=True)
class Part:
    """Frame slots ``start`` to ``stop`` (None: to the end) of recording ``item``."""

    item: int
    start: int
    stop: int | None


def _order(part: Part) -> int:
    """Within a stream: a split recording's head part first (its tail part, in another stream,
    waits for it), tail parts last."""
    if part.start > 0:
        return 2
    return 0 if part.stop is not None else 1


def plan_streams(
    slots: Sequence[int], streams: int, *, min_part: int = MIN_PART_FRAMES
) -> list[list[Part]]:
    """Cut the recordings' frame slots, end to end, into about ``streams`` equal parts.

    Parameters
    ----------
    slots : sequence of int
        The frame slots of each recording (announced; a count under 1 is taken as 1).
    streams : int
        Parts of the work to decode at once.
    min_part : int, keyword-only
        A recording is cut only where both sides keep this many slots, and its head part all
        the head's frames (else the cut moves to the nearer end of that recording).

    Returns
    -------
    list of list of Part
        One list per stream (at most ``streams``, none empty), in the order a stream measures
        them; a recording's last part runs to its end (``stop`` None: a video may hold more
        frames than its header says).
    """
    if streams < 1:
        raise ValueError(f"streams must be at least 1, not {streams}")
    sizes = [max(1, int(n)) for n in slots]
    starts = list(itertools.accumulate(sizes, initial=0))
    total = starts[-1]
    cuts = set()
    for k in range(1, streams):
        cut = total * k // streams
        i = bisect.bisect_right(starts, cut) - 1
        offset = cut - starts[i]
        if offset and (offset < max(min_part, HEAD_FRAMES) or sizes[i] - offset < min_part):
            cut = starts[i] if offset < sizes[i] - offset else starts[i + 1]
        if 0 < cut < total:
            cuts.add(cut)
    bounds = [0, *sorted(cuts), total]
    plan = []
    for lo, hi in itertools.pairwise(bounds):
        parts = []
        for i, size in enumerate(sizes):
            a, b = max(lo, starts[i]), min(hi, starts[i] + size)
            if a < b:
                stop = b - starts[i]
                parts.append(Part(i, a - starts[i], None if stop == size else stop))
        plan.append(sorted(parts, key=_order))
    return plan


class _RecordingState:
    """One recording's parts, what its head part found, and its warnings."""

    def __init__(self, index: int, recording: Recording, experiment: Experiment):
        self.index, self.recording, self.experiment = index, recording, experiment
        self.parts: list[_PartRun] = []
        self.axis_found = False  # the head part found the axis and how to read ranges
        self.whole = False  # the head part reads the whole recording (no tail parts)
        self.walls = None
        self.ranges = None
        self.warnings: list[str] = []
        self.reported = False  # done() was called for it
        self._seen: set[tuple] = set()

    def note(self, caught: Sequence[warnings.WarningMessage]) -> None:
        """Keep the warnings caught, each once per recording (as one ``catch_warnings`` over
        the whole recording would, under the default filter)."""
        for w in caught:
            key = (w.category, str(w.message), w.filename, w.lineno)
            if key not in self._seen:
                self._seen.add(key)
                self.warnings.append(f"{w.category.__name__}: {w.message}")

    def drop_tails(self) -> None:
        """Measure the recording whole in its head part: what the tail parts read is dropped."""
        self.whole = True
        for run in self.parts[1:]:
            run.close()
            run.rows.clear()
            run.finished = True

    def finished(self) -> bool:
        return all(run.finished for run in self.parts)

    def result(self) -> SpanRows:
        """The recording's rows as one pass gives them (or its first error)."""
        failed = next((run for run in self.parts if run.error is not None), None)
        found = tuple(self.warnings)
        if failed is not None:
            return SpanRows(error=failed.error, unexpected=failed.unexpected, warnings=found)
        head = self.parts[0]
        axis = head_axis(head.rows[:HEAD_FRAMES])
        if self.whole or len(self.parts) == 1:
            return SpanRows(tuple(head.rows), len(head.rows), axis, warnings=found)
        head_rows = SpanRows(tuple(head.rows), len(head.rows), axis, self.ranges)
        spans = [
            (Span(run.part.start, run.part.stop, axis, self.ranges), run.span_rows())
            for run in self.parts[1:]
        ]
        drop = self.experiment.kind == "drop"
        rows = tuple(merge_spans(head_rows, spans, drop=drop))
        return SpanRows(rows, len(rows), axis, warnings=found)


class _PartRun:
    """One part being measured, a frame per :meth:`step`."""

    def __init__(self, state: _RecordingState, part: Part):
        self.state, self.part = state, part
        self.rows: list[dict] = []
        self.finished = False
        self.error: str | None = None
        self.unexpected = False
        self._reads: Iterator[FrameRead] | None = None
        self._rows: Iterator[dict] | None = None
        self._head_reads: list[FrameRead] = []

    @property
    def is_head(self) -> bool:
        return self.part.start == 0

    def span_rows(self) -> SpanRows:
        return SpanRows(tuple(self.rows), self.part.start + len(self.rows))

    def step(self) -> bool:
        """Measure the part's next frame (starting it first); False while a tail part waits for
        its head part."""
        if self.finished:
            return True
        if not self.is_head and not self.state.axis_found:
            return False
        with warnings.catch_warnings(record=True) as caught:
            try:
                if self._rows is None:
                    self._start()
                row = next(self._rows, None)
                if row is None:
                    self._end()
                else:
                    self.rows.append(row)
                    if self.is_head and len(self.rows) == HEAD_FRAMES:
                        self._found_axis()
            except SDTError as exc:
                self._fail(str(exc), unexpected=False)
            except Exception as exc:  # a batch must survive one odd file: said, not raised
                self._fail(f"{type(exc).__name__} ({exc})", unexpected=True)
        self.state.note(caught)
        return True

    def _start(self) -> None:
        state = self.state
        if self.is_head:
            reads = read_ahead(iter_frames(state.recording.path, native=True))
            self._reads = reads
            frames = self._head_view(reads)
            walls = None
        else:
            reads = iter_range(state.ranges, self.part.start, self.part.stop, native=True)
            self._reads = frames = read_ahead(reads)
            walls = state.walls
        self._rows = recording_rows(frames, state.recording, state.experiment, walls)

    def _head_view(self, reads: Iterator[FrameRead]) -> Iterator[FrameRead]:
        """The head part's frame slots: up to its cut, unless the recording is read whole (it
        cannot be read in ranges, or its video ends before the cut)."""
        state = self.state
        for read in reads:
            if len(self._head_reads) < HEAD_FRAMES:
                self._head_reads.append(read)
            if read.loss == "missing" and not state.whole:
                state.drop_tails()  # the file ends before the cut: one pass says it as it is
            cut = self.part.stop
            if state.axis_found and not state.whole and cut is not None and read.index >= cut:
                return
            yield read

    def _found_axis(self) -> None:
        """After the head's frames: the axis and the ranges for the tail parts, or none."""
        state = self.state
        if len(state.parts) == 1 or state.whole:
            return
        state.ranges = frame_ranges(state.recording.path, self._head_reads)
        if state.ranges is None:
            state.drop_tails()
        else:
            state.walls = head_axis(self.rows)
        state.axis_found = True

    def _end(self) -> None:
        if self.is_head and not self.state.axis_found:
            self.state.drop_tails()  # fewer slots than the head's: nothing after them
            self.state.axis_found = True
        self.finished = True
        self.close()

    def _fail(self, error: str, *, unexpected: bool) -> None:
        self.error, self.unexpected = error, unexpected
        self.rows.clear()
        self.finished = True
        self.close()
        if self.is_head:
            self.state.drop_tails()
            self.state.axis_found = True

    def close(self) -> None:
        """Stop the part's decoding thread (and close its source)."""
        for it in (self._rows, self._reads):
            close = getattr(it, "close", None)
            if close is not None:
                close()


def measure_streams(
    items: Sequence[tuple[Recording, Experiment]],
    *,
    done: Callable[[int, SpanRows], None],
    streams: int = STREAMS,
) -> None:
    """Measure every recording, ``streams`` parts of the work decoded at once.

    Parameters
    ----------
    items : sequence of (Recording, Experiment)
        The recordings and their settings.
    done : callable
        ``done(i, rows)`` as recording ``i`` is finished (in the order they finish): its rows
        as one pass gives them (:func:`~sdt_pipeline.measure.spans.measure_head` with
        ``split=False``), or its error, and its warnings.
    streams : int, keyword-only
        Parts decoded at once (:data:`STREAMS`).
    """
    states = [_RecordingState(i, rec, exp) for i, (rec, exp) in enumerate(items)]
    slots = [announced_frames(rec.path) or 1 for rec, _ in items]
    plan = plan_streams(slots, streams, min_part=MIN_PART_FRAMES)
    queues = []
    for stream in plan:
        runs = [_PartRun(states[part.item], part) for part in stream]
        queues.append(deque(runs))
    for state in states:
        runs = [run for queue in queues for run in queue if run.state is state]
        state.parts = sorted(runs, key=lambda run: run.part.start)
    try:
        while any(queues):
            moved = False
            for queue in queues:
                if not queue:
                    continue
                run = queue[0]
                moved = run.step() or moved
                if run.finished:
                    queue.popleft()
                    state = run.state
                    if state.finished() and not state.reported:
                        state.reported = True
                        done(state.index, state.result())
            if not moved:  # every part waits for a head part: cannot happen (heads go first)
                raise RuntimeError("the frame streams wait for each other")
    finally:
        for queue in queues:
            for run in queue:
                run.close()
