"""A frame folder that grows while it is watched, measured a frame at a time as it grows.

A frame's row depends only on its pixels, on whether it is one of the head's
:data:`~sdt_pipeline.measure.spans.HEAD_FRAMES` frames (they search the capillary walls), and for
the later ones on the head's axis (:mod:`sdt_pipeline.measure.spans`). So once a folder holds
more frames than its head, the head is measured as a batch run measures it
(:func:`~sdt_pipeline.measure.spans.measure_head`), and every later frame as the span of a
batch run (:func:`~sdt_pipeline.measure.spans.measure_span`) as it lands: the rows are those of a
batch run on the folder as it is, and so is the frame table made of them
(:func:`~sdt_pipeline.pipeline.frame_tasks.finish_task`).

Only *settled* frames are measured (:mod:`~sdt_pipeline.watch.settle`): a file still being
written is not read. The rows are journalled as they are measured (``<bead
out>/.cache/live/<recording>.jsonl``, one JSON line per frame, floats exactly), so a watch that
was killed resumes where it stopped. Each row remembers its file (name, size, modification
time): a measured frame that vanishes or changes costs the rows from it on, measured again (said
once), so the rows always match the folder.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.config import Experiment
from sdt_pipeline.errors import SDTError
from sdt_pipeline.measure.spans import (
    HEAD_FRAMES,
    Span,
    SpanRows,
    head_axis,
    measure_head,
    measure_span,
)
from sdt_pipeline.pipeline.cache import CACHE_DIR_NAME, frame_settings_key, safe_name
from sdt_pipeline.pipeline.frame_tasks import FrameTask, TaskOutcome, finish_task
from sdt_pipeline.recordings import Recording, iter_frames
from sdt_pipeline.recordings.ranges import FrameRanges, frame_ranges
from sdt_pipeline.watch.settle import FileSig

__all__ = [
    "HEAD_FRAME_FROM",
    "LIVE_DIR_NAME",
    "GrowingFolder",
    "Job",
    "live_table_path",
    "measure_head_frame",
]

log = logging.getLogger(__name__)

#: The folder (under a bead's cache folder) of the watch's journals and live frame tables.
LIVE_DIR_NAME = "live"


def live_table_path(bead_out: Path, recording: Recording) -> Path:
    """Where the watch keeps a recording's current frame table."""
    return bead_out / CACHE_DIR_NAME / LIVE_DIR_NAME / f"{safe_name(recording.name)}.csv"


# What a row's values come back from JSON as they went in.
_SCALARS = (bool, int, float, str, type(None))


def _json_value(value: object) -> object:
    """A row's numpy scalars as Python ones (floats keep every bit through JSON)."""
    item = getattr(value, "item", None)
    return item() if callable(item) else value


@dataclass(frozen=True)
class Job:
    """Frames ``start`` to ``stop`` of a growing folder to measure, their files, and what to
    call: plain, picklable data, so that a worker process measures them while this one writes
    the results.

    ``kind`` is ``"head"`` (:func:`~sdt_pipeline.measure.spans.measure_head`: the head in one
    pass), ``"span"`` (:func:`~sdt_pipeline.measure.spans.measure_span`: later frames) or
    ``"head_frame"`` (:func:`measure_head_frame`: one frame of the head, measured as it lands).
    """

    generation: int
    start: int
    stop: int
    sigs: tuple[FileSig, ...]
    kind: str
    args: tuple

    @property
    def is_head(self) -> bool:
        return self.kind == "head"

    def run(self) -> SpanRows:
        """The job's rows, measured in this process."""
        return _JOB_FUNCTIONS[self.kind](*self.args)


#: Settled frames a folder needs before its head's frames are measured one by one (reading
#: its frames in ranges needs three decoded frames, and one more after them).
HEAD_FRAME_FROM = 4


def measure_head_frame(
    recording: Recording, experiment: Experiment, index: int, ranges: FrameRanges | None
) -> SpanRows:
    """Frame ``index`` of a folder's head alone, as the head's one pass measures it (it finds
    the walls itself: its row depends only on its pixels), read as ``ranges`` says, else as
    :func:`~sdt_pipeline.recordings.ranges.frame_ranges` says from the folder's first three
    frames (returned in ``ranges``; an ``error`` when the folder cannot be read so)."""
    if ranges is None:
        try:
            reads = iter_frames(recording.path, native=True)
            try:
                first = list(itertools.islice(reads, 3))
            finally:
                reads.close()
            ranges = frame_ranges(recording.path, first)
        except SDTError as exc:
            return SpanRows(error=str(exc))
        if ranges is None:
            return SpanRows(error="not readable in ranges")
    span = Span(index, index + 1, None, ranges)
    return dataclasses.replace(measure_span(recording, experiment, span), ranges=ranges)


_JOB_FUNCTIONS = {"head": measure_head, "span": measure_span, "head_frame": measure_head_frame}


def _same_reading(a: FrameRanges, b: FrameRanges) -> bool:
    return (a.shape, a.channel, a.decoder) == (b.shape, b.channel, b.decoder)


@dataclass
class GrowingFolder:
    """The rows measured so far of one frame folder, and its journal.

    Attributes
    ----------
    bead : str
    recording : Recording
    experiment : Experiment
    journal : Path
    files : list of FileSig
        The frame files measured, in order (one per row).
    rows : list of dict
        Their rows (the head's first).
    head : SpanRows or None
        The head's walls and how to read the later frames (None until measured).
    incremental : bool
        False when the folder cannot be read in ranges (fewer than three decodable frames in
        its head, an unexpected error): the caller measures it whole, as a batch run does.
    generation : int
        Counts the :meth:`forget_from` calls: a :class:`Job` made before one is stale.
    by_frame : bool
        The head's frames are measured one by one as they land (False once that failed: a
        lost frame, another reading: the head is then measured in one pass).
    head_parts : list of (FileSig, dict)
        The head's frames measured so far, one by one (the head is whole at
        :data:`HEAD_FRAMES` of them).
    head_ranges : FrameRanges or None
        How the first of them read the folder.
    """

    bead: str
    recording: Recording
    experiment: Experiment
    journal: Path
    files: list[FileSig] = field(default_factory=list)
    rows: list[dict] = field(default_factory=list)
    head: SpanRows | None = None
    incremental: bool = True
    generation: int = 0
    by_frame: bool = True
    head_parts: list[tuple[FileSig, dict]] = field(default_factory=list)
    head_ranges: FrameRanges | None = None

    @classmethod
    def open(cls, bead: str, bead_out: Path, recording: Recording, experiment: Experiment):
        """The folder's state, resumed from its journal when one matches the settings."""
        table = live_table_path(bead_out, recording)
        state = cls(bead, recording, experiment, table.with_suffix(".jsonl"))
        state._resume()
        return state

    # -- journal -------------------------------------------------------------------------

    def _header(self) -> dict:
        return {
            "settings": frame_settings_key(self.experiment, self.recording.rpm),
            "path": str(self.recording.path),
        }

    def _resume(self) -> None:
        """Load the journal (a torn last line, from a kill, is left out)."""
        try:
            lines = self.journal.read_text(encoding="utf-8").splitlines()
        except OSError:
            return
        records = []
        for line in lines:
            try:
                records.append(json.loads(line))
            except ValueError:
                break
        if len(records) < 2 + HEAD_FRAMES or records[0] != self._header():
            return
        head = records[1].get("head")
        if not isinstance(head, dict):
            return
        frames = records[2:]
        if not all(isinstance(v, _SCALARS) for f in frames for v in f["row"].values()):
            return  # a value JSON does not give back as it was: measure again
        self.files = [FileSig(*f["file"]) for f in frames]
        self.rows = [f["row"] for f in frames]
        ranges = FrameRanges(
            Path(self.recording.path), "folder", len(frames), tuple(head["shape"]), head["channel"]
        )
        head_rows = tuple(self.rows[:HEAD_FRAMES])
        self.head = SpanRows(head_rows, HEAD_FRAMES, head_axis(head_rows), ranges)

    def _rewrite_journal(self) -> None:
        from sdt_pipeline.io import atomic_write_text

        if self.head is None:
            self.journal.unlink(missing_ok=True)
            return
        ranges = self.head.ranges
        lines = [self._header(), {"head": {"shape": list(ranges.shape), "channel": ranges.channel}}]
        lines += [self._line(f, r) for f, r in zip(self.files, self.rows, strict=True)]
        atomic_write_text(self.journal, "".join(json.dumps(x) + "\n" for x in lines))

    @staticmethod
    def _line(sig: FileSig, row: dict) -> dict:
        return {"file": list(sig), "row": {k: _json_value(v) for k, v in row.items()}}

    def _append(self, sigs: Sequence[FileSig], rows: Sequence[dict]) -> None:
        with open(self.journal, "a", encoding="utf-8") as handle:
            for sig, row in zip(sigs, rows, strict=True):
                handle.write(json.dumps(self._line(sig, row)) + "\n")

    # -- measuring -----------------------------------------------------------------------

    def forget_from(self, index: int, why: str) -> None:
        """Drop the rows from frame ``index`` on (the head's: all of them), saying why once."""
        if index >= len(self.rows):
            return
        log.warning("%s/%s: %s; measuring again from it", self.bead, self.recording.name, why)
        self.generation += 1  # what is being measured from before this is dropped
        self.head_parts, self.head_ranges = [], None
        if index < HEAD_FRAMES:
            self.files, self.rows, self.head = [], [], None
        else:
            del self.files[index:], self.rows[index:]
        self._rewrite_journal()

    def sync(self, settled: Sequence[FileSig]) -> None:
        """Compare the measured files with the folder's settled frames (in order); a frame
        that vanished or changed costs the rows from it on."""
        for i, sig in enumerate(self.files):
            if i >= len(settled):
                self.forget_from(i, f"frame {sig.name} vanished")
                return
            if settled[i] != sig:
                what = "changed" if settled[i].name == sig.name else "vanished or was replaced"
                self.forget_from(i, f"frame {sig.name} {what} after it was measured")
                return

    def pending(self, settled: Sequence[FileSig]) -> int:
        """How many settled frames are not measured yet (none while the folder is too short
        for its head: the caller measures it whole)."""
        least = HEAD_FRAME_FROM if self.by_frame else HEAD_FRAMES + 1
        if not self.incremental or (self.head is None and len(settled) < least):
            return 0
        return max(0, len(settled) - len(self.files))

    def next_job(
        self, settled: Sequence[FileSig], *, max_frames: int, queued: int = 0, by_frame=True
    ) -> Job | None:
        """The next frames to measure (a :class:`Job`, to run anywhere: :meth:`Job.run` in
        this process or a worker's), ``queued`` frames after the measured ones being measured
        already; None when there is nothing to measure yet.

        The head's frames go one by one once :data:`HEAD_FRAME_FROM` frames are settled (with
        ``by_frame`` and while that works), else the head goes in one pass once the folder
        holds more than :data:`HEAD_FRAMES` settled frames (the caller measures a folder that
        stops short of it whole) and nothing else is queued. The later frames need its axis.
        """
        if not self.incremental:
            return None
        if self.head is None and by_frame and self.by_frame:
            index = len(self.head_parts) + queued
            if len(settled) < HEAD_FRAME_FROM or index >= min(HEAD_FRAMES, len(settled)):
                return None
            if self.head_ranges is None and queued:
                return None  # the first tells the others how to read the folder: read it once
            args = (self.recording, self.experiment, index, self.head_ranges)
            return Job(self.generation, index, index + 1, (settled[index],), "head_frame", args)
        if self.head is None:
            if len(settled) <= HEAD_FRAMES or queued:
                return None
            sigs = tuple(settled[:HEAD_FRAMES])
            args = (self.recording, self.experiment)
            return Job(self.generation, 0, HEAD_FRAMES, sigs, "head", args)
        start = len(self.files) + queued
        stop = min(len(settled), start + max_frames)
        if stop <= start:
            return None
        span = Span(start, stop, self.head.walls, self.head.ranges)
        sigs = tuple(settled[start:stop])
        return Job(
            self.generation, start, stop, sigs, "span", (self.recording, self.experiment, span)
        )

    def take(self, job: Job, result: SpanRows) -> int:
        """Keep a job's rows (in order: each job right after the last one taken); how many
        frames were added. A job from before a :meth:`forget_from`, or not next, is dropped."""
        if job.generation != self.generation or not self.incremental:
            return 0
        if job.kind == "head_frame":
            return self._take_head_frame(job, result)
        if job.start != len(self.files):
            return 0
        if job.is_head:
            if result.error is not None or result.ranges is None or result.end != HEAD_FRAMES:
                self.incremental = False  # read in one pass, as a batch run reads it
                return 0
            return self._set_head(result, list(job.sigs))
        if result.error is not None or len(result.rows) != job.stop - job.start:
            self.incremental = False
            return 0
        self.files += job.sigs
        self.rows += result.rows
        self._append(job.sigs, result.rows)
        return job.stop - job.start

    def _take_head_frame(self, job: Job, result: SpanRows) -> int:
        """One frame of the head; the head once all of them are in. A frame lost, or read
        otherwise than the first: the head is measured in one pass instead (as the batch run
        measures it)."""
        if job.start != len(self.head_parts) or self.head is not None:
            return 0
        ranges = result.ranges
        if (
            result.error is not None
            or len(result.rows) != 1
            or result.rows[0].get("read_error")
            or ranges is None
            or (self.head_ranges is not None and not _same_reading(ranges, self.head_ranges))
        ):
            self.by_frame, self.head_parts, self.head_ranges = False, [], None
            self.generation += 1  # the other head frames being measured are dropped
            return 0
        self.head_ranges = self.head_ranges or ranges
        self.head_parts.append((job.sigs[0], result.rows[0]))
        if len(self.head_parts) < HEAD_FRAMES:
            return 0
        rows = tuple(row for _, row in self.head_parts)
        head = SpanRows(rows, HEAD_FRAMES, head_axis(rows), self.head_ranges)
        return self._set_head(head, [sig for sig, _ in self.head_parts])

    def _set_head(self, head: SpanRows, sigs: list[FileSig]) -> int:
        self.head, self.head_parts = head, []
        self.files, self.rows = sigs, list(head.rows)
        self._rewrite_journal()
        return HEAD_FRAMES

    def measure(self, settled: Sequence[FileSig], *, max_frames: int) -> int:
        """Measure up to ``max_frames`` of the settled frames not measured yet, in this
        process (the head in one pass); how many were."""
        job = self.next_job(settled, max_frames=max_frames, by_frame=False)
        return 0 if job is None else self.take(job, job.run())

    def table(self, bead_out: Path) -> TaskOutcome:
        """Write the frame table of the rows measured so far (as a batch run would make it of
        a folder holding these frames) to :func:`live_table_path`."""
        task = FrameTask(
            self.bead, self.recording, self.experiment, live_table_path(bead_out, self.recording)
        )
        return finish_task(task, (), self.rows)

    def write_table(self, path: Path) -> TaskOutcome:
        """Write the frame table to ``path`` (the batch run's cache file, at the end)."""
        task = FrameTask(self.bead, self.recording, self.experiment, path)
        return finish_task(task, (), self.rows)
