"""The frame analyses of a run: every recording measured, in parallel where it pays.

With ``jobs`` 1 they run in this process, a recording at a time, decoding ahead in a thread.
With ``jobs`` > 1 (the default from two cores on:
:func:`~sdt_pipeline.measure.workers.default_jobs`) this process measures too, in a thread,
beside ``jobs - 1`` worker processes (started early by ``sdt-analyze``:
:func:`~sdt_pipeline.measure.workers.start_early`): it starts at once. A long recording is
measured in spans of frames (:mod:`sdt_pipeline.measure.spans`): first the head of every
recording (the frames that find the capillary walls), then, as each head comes back, the rest
of its recording cut into spans (:data:`SPAN_FRAMES` frames, and at least one per process),
each span taken by whichever process is free first, so that all stay busy whatever the number
and length of the recordings. The rows of a recording's spans are put back in order here and
its frame table is written to its cache file; the table is the one a single pass over the
recording gives, whatever ``jobs``. Every process decodes its next
frames in a thread while it measures the current one.

The workers import only the frame stage (no pandas, scipy, fit or report; a liquid drop's
analysis needs scipy): they start in a fraction of a second. Every kind's recordings go the same
way: its frame steps (rows, lost rows, the table) are its entry of :data:`sdt_pipeline.kinds.KINDS`.
"""

from __future__ import annotations

import collections
import concurrent.futures
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.config import Experiment
from sdt_pipeline.errors import SDTError
from sdt_pipeline.kinds import kind_of
from sdt_pipeline.measure.spans import (
    MIN_SPAN_FRAMES,
    Span,
    SpanRows,
    measure_head,
    measure_span,
    merge_spans,
    one_opencv_thread,
    split_spans,
)
from sdt_pipeline.measure.workers import discard_early, take_early, worker_pool
from sdt_pipeline.pipeline import outputs
from sdt_pipeline.recordings import Recording, announced_frames

__all__ = [
    "SPAN_FRAMES",
    "FrameTask",
    "TaskOutcome",
    "finish_task",
    "run_frame_tasks",
]

#: Frames per span of a long recording: enough that a span's start (a seek, a thread) is
#: negligible, few enough that the last spans even out the workers' loads.
SPAN_FRAMES = 32
#: Recordings of fewer frames than this in all: not worth starting worker processes.
MIN_POOL_FRAMES = 48


@dataclass(frozen=True)
class FrameTask:
    """One recording to analyse, and where its frame table goes (plain, picklable data)."""

    sample: str
    recording: Recording
    experiment: Experiment
    cache_file: Path


@dataclass(frozen=True)
class TaskOutcome:
    """What became of one recording: None or why it was skipped, None or the error writing its
    cache file, and the Python warnings raised meanwhile (plain, picklable data)."""

    skipped: str | None = None
    write_error: str | None = None
    warnings: tuple[str, ...] = ()


@dataclass
class _Pending:
    """A recording being measured in spans."""

    head: SpanRows
    spans: list[Span]
    results: dict[int, SpanRows] = field(default_factory=dict)


def _unexpected(task: FrameTask, what: str) -> str:
    return f"{task.recording.path}: unexpected {what} in the frame analysis; please report it"


def finish_task(task: FrameTask, pieces: Sequence[SpanRows], rows: Sequence[dict]) -> TaskOutcome:
    """Write a recording's frame table from its rows (to ``task.cache_file``); what became of
    it. ``pieces`` are the parts the rows were measured in (their errors and warnings)."""
    context = f"{task.sample}/{task.recording.name}"
    found = tuple(f"{context}: {w}" for piece in pieces for w in piece.warnings)
    failed = next((p for p in pieces if p.error is not None), None)
    if failed is not None and failed.unexpected:
        return TaskOutcome(skipped=_unexpected(task, failed.error), warnings=found)
    error = failed.error if failed is not None else None
    finish = kind_of(task.experiment.kind).finish_recording
    try:
        table = finish(rows, task.recording, task.experiment, error=error)
    except SDTError as exc:
        return TaskOutcome(skipped=str(exc), warnings=found)
    try:
        outputs.write_csv(task.cache_file, table)
    except OSError as exc:
        return TaskOutcome(write_error=outputs.os_error_message(exc), warnings=found)
    return TaskOutcome(warnings=found)


def _n_spans(remaining: int, jobs: int, *, last: bool = False) -> int:
    """Spans for ``remaining`` frames: :data:`SPAN_FRAMES` each, at least one per worker; the
    ``last`` recording's of :data:`~sdt_pipeline.measure.spans.MIN_SPAN_FRAMES` (its spans end
    the run: the processes then finish within a short span of each other, not a long one)."""
    size = MIN_SPAN_FRAMES if last else SPAN_FRAMES
    return max(math.ceil(remaining / size), min(jobs, remaining // MIN_SPAN_FRAMES), 1)


def _run_serial(tasks: Sequence[FrameTask], done: Callable[[int, TaskOutcome], None]) -> None:
    """In this process, a recording at a time (decoding ahead in a thread)."""
    with one_opencv_thread():
        for i, task in enumerate(tasks):
            result = measure_head(task.recording, task.experiment, split=False)
            done(i, finish_task(task, [result], result.rows))


def run_frame_tasks(
    tasks: Sequence[FrameTask], *, jobs: int, done: Callable[[int, TaskOutcome], None]
) -> None:
    """Analyse every task's recording and write its frame table; ``done(i, outcome)`` as each
    recording is finished (in the order they finish).

    Parameters
    ----------
    tasks : sequence of FrameTask
    jobs : int
        Processes measuring: this one and ``jobs - 1`` workers (1: everything in this process).
    done : callable
        Called once per task.
    """
    if jobs <= 1 or not tasks or _few_frames(tasks):
        discard_early()
        _run_serial(tasks, done)
        return
    pool = take_early(jobs) or worker_pool(jobs - 1)  # those sdt-analyze started, if any
    here = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="sdt-frames")
    try:
        with one_opencv_thread():
            _Scheduler(tasks, jobs, done, pool, here).run()
    finally:
        here.shutdown(wait=True, cancel_futures=True)
        # wait for the workers started (a run of MIN_POOL_FRAMES is longer than a start):
        # their output goes to this run's log, and none is left running after it
        pool.shutdown(wait=True, cancel_futures=True)


def _few_frames(tasks: Sequence[FrameTask]) -> bool:
    """Fewer than :data:`MIN_POOL_FRAMES` frames in all (as the files announce them)."""
    total = 0
    for task in tasks:
        total += announced_frames(task.recording.path) or 0
        if total >= MIN_POOL_FRAMES:
            return False
    return True


class _Scheduler:
    """Heads first, then each recording's spans as its head comes back; each piece to this
    process's thread (``here``) or to the ``pool``, whichever has a free place first."""

    def __init__(self, tasks, jobs, done, pool, here):
        self.tasks, self.jobs, self.done = tasks, jobs, done
        self.places = {id(pool): jobs - 1, id(here): 1}
        self.executors = (here, pool)  # this process first: it is up at once
        self.queue: collections.deque = collections.deque(
            (measure_head, i, None, (task.recording, task.experiment))
            for i, task in enumerate(tasks)
        )
        self.futures: dict[concurrent.futures.Future, tuple[int, int | None, object]] = {}
        self.pending: dict[int, _Pending] = {}

    def _submit(self) -> None:
        for executor in self.executors:
            while self.queue and self.places[id(executor)] > 0:
                fn, i, part, args = self.queue.popleft()
                self.futures[executor.submit(fn, *args)] = (i, part, executor)
                self.places[id(executor)] -= 1

    def run(self) -> None:
        self._submit()
        while self.futures:
            finished, _ = concurrent.futures.wait(
                self.futures, return_when=concurrent.futures.FIRST_COMPLETED
            )
            for future in finished:
                i, part, executor = self.futures.pop(future)
                self.places[id(executor)] += 1
                self._finished(i, part, future.result())
            self._submit()

    def _finished(self, i: int, part: int | None, result: SpanRows) -> None:
        task = self.tasks[i]
        if part is not None:
            state = self.pending[i]
            state.results[part] = result
            if len(state.results) == len(state.spans):
                del self.pending[i]
                self.done(i, _merged(task, state))
            return
        if result.ranges is None or result.error is not None:
            self.done(i, finish_task(task, [result], result.rows))
            return
        heads_left = any(p is None for _, p, _ in self.futures.values()) or any(
            fn is measure_head for fn, *_ in self.queue
        )
        n_spans = _n_spans(result.ranges.n_slots, self.jobs, last=not heads_left)
        bounds = split_spans(result.ranges, result.end, n_spans)
        spans = [Span(a, b, result.walls, result.ranges) for a, b in bounds]
        self.pending[i] = _Pending(result, spans)
        for k, span in enumerate(spans):
            self.queue.append((measure_span, i, k, (task.recording, task.experiment, span)))


def _merged(task: FrameTask, state: _Pending) -> TaskOutcome:
    results = [state.results[k] for k in range(len(state.spans))]
    pieces = [state.head, *results]
    if any(p.error is not None for p in pieces):
        return finish_task(task, pieces, ())
    pairs = list(zip(state.spans, results, strict=True))
    rows = merge_spans(state.head, pairs, task.experiment)
    return finish_task(task, pieces, rows)
