"""The state of ``sdt-analyze --watch`` (:class:`Session`): planning the folder again, measuring
what settled, rewriting the results as a batch run would on the frames measured so far, and
at the end handing the measured tables to the batch run (:mod:`~sdt_pipeline.watch.follow`
runs the loop).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import contextvars
import dataclasses
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.errors import SDTError
from sdt_pipeline.pipeline import outputs
from sdt_pipeline.pipeline.cache import (
    SampleAnalyses,
    cache_path,
    forget_sample_records,
    prune_cache,
    recording_cache_key,
)
from sdt_pipeline.pipeline.execute import RunResult, run_plan
from sdt_pipeline.pipeline.frame_tasks import FrameTask, run_frame_tasks
from sdt_pipeline.pipeline.plan import AnalyzeOptions, RunPlan, SamplePlan, plan_run
from sdt_pipeline.pipeline.run import RunIdentity, mark_complete
from sdt_pipeline.pipeline.sample import SampleOutcome, finish_sample
from sdt_pipeline.recordings import Recording, frame_files
from sdt_pipeline.watch.frames import GrowingFolder, live_table_path
from sdt_pipeline.watch.live import LivePage, Sample, make_report_refresh, sample_view
from sdt_pipeline.watch.settle import SETTLE_S, Settler, file_sig

__all__ = [
    "BEHIND_S",
    "MEASURE_SLICE_S",
    "UPDATE_S",
    "Session",
    "WatchOptions",
    "hidden_from_terminal",
    "in_loop",
]

log = logging.getLogger(__name__)

#: Seconds between two rewrites of the results, at least (more when an update takes longer).
UPDATE_S = 2.0
#: Seconds of measuring before the loop looks at the folder and the results again.
MEASURE_SLICE_S = 1.0
#: Frames settled for longer than this and not yet measured: the watch is behind (said).
BEHIND_S = 5.0
#: Seconds between two rewrites of frames.csv alone, at least (between full updates).
FRAMES_S = 0.5
#: Seconds the loop waits for file-system events before it looks again anyway.
TICK_S = 0.2

_IN_LOOP = contextvars.ContextVar("sdt_watch_loop", default=False)


def hidden_from_terminal(record: logging.LogRecord) -> bool:
    """Whether a log record belongs in the log file only: anything the pipeline logs while the
    watch rewrites its live results (a speed not recorded yet is not worth a line), but the
    watch's own messages and errors."""
    if not _IN_LOOP.get() or record.levelno >= logging.ERROR:
        return False
    return not record.name.startswith(__name__.rsplit(".", 1)[0])


@contextlib.contextmanager
def in_loop() -> Iterator[None]:
    """Inside, what the pipeline logs goes to the log file only (:func:`hidden_from_terminal`)."""
    token = _IN_LOOP.set(True)
    try:
        yield
    finally:
        _IN_LOOP.reset(token)


@dataclass(frozen=True)
class WatchOptions:
    """How the watch runs.

    Attributes
    ----------
    until_idle_s : float or None
        Stop after this many seconds without a new file (and nothing left to measure); None:
        until Ctrl-C or ``stop``.
    update_s : float
        Seconds between two rewrites of the results, at least.
    settle_s : float
        Seconds a file must stay unchanged before it is read.
    """

    until_idle_s: float | None = None
    update_s: float = UPDATE_S
    settle_s: float = SETTLE_S


@dataclass
class _Whole:
    """A recording measured whole (one file, or a short folder): what it was measured at."""

    sig: tuple = ()
    table: Path | None = None
    skipped: str | None = None


@dataclass
class _State:
    plan: RunPlan | None = None
    folders: dict[tuple[str, str], GrowingFolder] = field(default_factory=dict)
    whole: dict[tuple[str, str], _Whole] = field(default_factory=dict)
    dirty_beads: set[str] = field(default_factory=set)
    samples: dict[str, Sample] = field(default_factory=dict)
    outcomes: dict[str, SampleOutcome] = field(default_factory=dict)
    waiting_since: dict[tuple[str, str], float] = field(default_factory=dict)
    last_new: float = 0.0
    behind: bool = False
    said: set[str] = field(default_factory=set)
    replan: bool = True
    pending: dict[tuple[str, str], int] = field(default_factory=dict)
    fresh: set[tuple[str, str]] = field(default_factory=set)
    unsettled: set[tuple[str, str]] = field(default_factory=set)
    touched: set[str] = field(default_factory=set)
    looked: set[tuple[str, str]] = field(default_factory=set)
    new_rows: set[str] = field(default_factory=set)
    current: dict[str, str] = field(default_factory=dict)
    changed: set[str] = field(default_factory=set)


class Session:
    """The state of a watch: what is planned, measured and shown (:mod:`~sdt_pipeline.watch.follow`
    drives it)."""

    def __init__(self, video_dir: Path, out_dir: Path | None, options: AnalyzeOptions, watch):
        self.video_dir, self.options, self.watch = Path(video_dir), options, watch
        self.out_dir = out_dir
        self.settler = Settler(watch.settle_s)
        self.state = _State(last_new=time.monotonic())
        self.measured = 0
        self.started = time.monotonic()

    # -- planning ------------------------------------------------------------------------

    def plan(self) -> None:
        """Plan the folder again; while it cannot be planned (no recording yet...), wait."""
        try:
            plan = plan_run(self.video_dir, out_dir=self.out_dir, options=self.options)
        except SDTError as exc:
            self._say_once(f"waiting: {exc}", level=logging.INFO)
            return
        self.state.plan, self.state.replan = plan, False
        for bead in plan.samples:
            if bead.experiment is None:
                continue
            for rec in bead.recordings:
                key = (bead.name, rec.name)
                folder = self.state.folders.get(key)
                stale = folder is not None and (
                    folder.recording != rec or folder.experiment != bead.experiment
                )
                if Path(rec.path).is_dir() and (folder is None or stale):
                    self.state.folders[key] = GrowingFolder.open(
                        bead.name, bead.out_dir, rec, bead.experiment
                    )
                    self.state.dirty_beads.add(bead.name)

    def _say_once(self, text: str, level: int = logging.WARNING) -> None:
        if text not in self.state.said:
            self.state.said.add(text)
            log.log(level, "%s", text)

    # -- measuring -----------------------------------------------------------------------

    def measure(self, budget_s: float) -> int:
        """Measure what is settled, oldest first, for about ``budget_s``; frames measured."""
        plan = self.state.plan
        if plan is None:
            return 0
        deadline = time.monotonic() + budget_s
        done = 0
        for bead in plan.samples:
            if bead.experiment is None:
                continue
            for rec in bead.recordings:
                if time.monotonic() > deadline:
                    return done
                n = self._measure_recording(bead, rec, deadline)
                if n:
                    done += n
                    self.state.dirty_beads.add(bead.name)
                    self.state.new_rows.add(bead.name)
                    self.state.fresh.add((bead.name, rec.name))
        return done

    def _measure_recording(self, bead: SamplePlan, rec: Recording, deadline: float) -> int:
        key = (bead.name, rec.name)
        path = Path(rec.path)
        folder = self.state.folders.get(key)
        if folder is not None and folder.incremental:
            if self._quiet(key, str(path)):
                return 0  # nothing happened in it since it was last looked at
            files = frame_files(path).frames if path.is_dir() else ()
            self._check_measured(folder, files)
            new, complete = self.settler.settled_prefix(files[len(folder.files) :])
            self._note_unsettled(key, complete)
            settled = [*folder.files, *new]
            self._note_waiting(key, folder.pending(settled))
            n = 0
            while folder.incremental and folder.pending(settled) and time.monotonic() < deadline:
                before = len(folder.rows)
                got = folder.measure(settled, max_frames=8)
                if not got:
                    break
                n += got
                self._say_lost(folder.rows[before:])
            if n:
                self.settler.forget(path / s.name for s in folder.files[-n:])
                self.state.current[bead.name] = rec.name
                self.measured += n
            self._note_waiting(key, folder.pending(settled))
            if folder.incremental and (folder.head is not None or not complete):
                return n
            if len(settled) == 0:
                return n
        return self._measure_whole(bead, rec) if self._whole_due(key, path) else 0

    def _quiet(self, key: tuple[str, str], path: str) -> bool:
        """Whether a frame folder need not be listed now: it was, no event came from it
        since, nothing in it waits to settle or to be measured."""
        if key not in self.state.looked:  # the first look: the files as the journal has them?
            self.state.looked.add(key)
            folder = self.state.folders[key]
            files = frame_files(path).frames
            folder.sync([file_sig(f) for f in files[: len(folder.files)]])
            return False
        if path in self.state.touched:
            self.state.touched.discard(path)
            return False
        return key not in self.state.unsettled and not self.state.pending.get(key)

    def _check_measured(self, folder: GrowingFolder, files) -> None:
        """A measured frame whose file vanished, or changed (an event said so), is measured
        again, with every frame after it."""
        names = [f.name for f in files]
        prefix = str(Path(folder.recording.path)) + "/"
        changed = {p[len(prefix) :] for p in self.state.changed if p.startswith(prefix)}
        self.state.changed -= {prefix + name for name in changed}
        for i, sig in enumerate(folder.files):
            if i >= len(names) or names[i] != sig.name:
                folder.forget_from(i, f"frame {sig.name} vanished (or another took its place)")
                return
            if sig.name in changed and file_sig(files[i]) != sig:
                folder.forget_from(i, f"frame {sig.name} changed after it was measured")
                return

    def _say_lost(self, rows: list[dict]) -> None:
        for row in rows:
            if row.get("read_error"):
                self._say_once(f"{row['read_error']} (that frame is left out)")

    def _note_unsettled(self, key: tuple[str, str], complete: bool) -> None:
        if complete:
            self.state.unsettled.discard(key)
        else:
            self.state.unsettled.add(key)

    def _note_waiting(self, key: tuple[str, str], pending: int) -> None:
        self.state.pending[key] = pending
        if pending:
            self.state.waiting_since.setdefault(key, time.monotonic())
        else:
            self.state.waiting_since.pop(key, None)

    def _whole_due(self, key: tuple[str, str], path: Path) -> bool:
        """A recording measured whole: due when it is settled and not measured as it is."""
        files = frame_files(path).frames if path.is_dir() else (path,)
        sigs, complete = self.settler.settled_prefix(files)
        self._note_unsettled(key, complete)
        if not complete or not sigs:
            return False
        return self.state.whole.get(key, _Whole()).sig != tuple(sigs)

    def _measure_whole(self, bead: SamplePlan, rec: Recording) -> int:
        key = (bead.name, rec.name)
        path = Path(rec.path)
        files = frame_files(path).frames if path.is_dir() else (path,)
        sigs, _ = self.settler.settled_prefix(files)
        cache_key = recording_cache_key(rec, bead.experiment)
        cached = cache_path(bead.out_dir, rec, cache_key)
        whole = _Whole(tuple(sigs), cached)
        if not cached.is_file():
            cached.parent.mkdir(parents=True, exist_ok=True)
            outcomes = []
            run_frame_tasks(
                [FrameTask(bead.name, rec, bead.experiment, cached)],
                jobs=1,
                done=lambda i, o: outcomes.append(o),
            )
            whole.skipped = outcomes[0].skipped or outcomes[0].write_error
            if whole.skipped is None:
                prune_cache(cached)
            else:
                self._say_once(f"{bead.name}: {rec.name}: {whole.skipped}")
        self.state.whole[key] = whole
        self.state.dirty_beads.add(bead.name)
        self.state.current[bead.name] = rec.name
        self.measured += len(sigs)
        return len(sigs)

    # -- results -------------------------------------------------------------------------

    def behind_check(self) -> None:
        """Say when frames wait to be measured for longer than :data:`BEHIND_S`, and when the
        watch caught up."""
        now = time.monotonic()
        oldest = min(self.state.waiting_since.values(), default=now)
        if now - oldest > BEHIND_S and not self.state.behind:
            self.state.behind = True
            log.warning(
                "behind: %d settled frame(s) wait, the oldest for %.0f s (%.1f frames/s "
                "measured); catching up, none skipped",
                sum(self.state.pending.values()),
                now - oldest,
                self.measured / max(time.monotonic() - self.started, 1e-9),
            )
        elif self.state.behind and not self.state.waiting_since:
            self.state.behind = False
            log.warning("caught up: every frame that arrived is measured")

    def start_update(self, run: RunIdentity, pool) -> concurrent.futures.Future | None:
        """Start rewriting the results of the beads that changed, in ``pool``'s thread (the
        frame tables written here first), while this thread goes on measuring."""
        plan = self.state.plan
        if plan is None:
            return None
        jobs = []
        for bead in plan.samples:
            if bead.name in self.state.dirty_beads and (inputs := self._live_inputs(bead)):
                jobs.append((bead, *inputs))
        self.state.dirty_beads.clear()
        self.state.new_rows.clear()
        if not jobs:
            return None
        context = contextvars.copy_context()  # its records are the loop's, as this thread's
        return pool.submit(context.run, self._finish_live, jobs, run)

    def _finish_live(self, jobs, run: RunIdentity) -> list:
        """Each bead's results from its frames measured so far (in the update thread)."""
        done = []
        for bead, live, analyses in jobs:
            forget_sample_records(bead.out_dir)  # no record vouches for these files any more
            outcome = finish_sample(live, analyses, self.options, run)
            make_report_refresh(bead.out_dir / "report.html")  # until the batch run's report
            frames = None
            with contextlib.suppress(OSError, ValueError):
                frames = outputs.read_table(bead.out_dir / "frames.csv")
            done.append((bead, outcome, frames))
        return done

    def end_update(self, done: list, run: RunIdentity, page: LivePage, show) -> None:
        """The summary, the live page and the lines from a finished update."""
        plan = self.state.plan
        for bead, outcome, frames in done:
            self.state.outcomes[bead.name] = outcome
            current = self.state.current.get(bead.name)
            self.state.samples[bead.name] = sample_view(
                bead, outcome, frames, plan.out_dir, current
            )
        rows = [o.row for o in self.state.outcomes.values()]
        if rows:
            outputs.write_summary(plan.out_dir, rows, run_id=run.id)
        self._show(page, show, final=False)

    def _show(self, page: LivePage, show, *, final: bool) -> None:
        samples = list(self.state.samples.values())
        extra = self._behind_words()
        page.write(samples, final=final, note=extra)
        if show is not None:
            lines = [s.line + (f"; {extra}" if extra else "") for s in samples]
            show(lines or [f"watching {self.video_dir}: no frames yet"])

    def _behind_words(self) -> str:
        if not self.state.waiting_since:
            return ""
        waited = time.monotonic() - min(self.state.waiting_since.values())
        return f"behind by {waited:.0f} s, catching up" if waited > BEHIND_S else ""

    def _live_inputs(self, bead: SamplePlan) -> tuple[SamplePlan, SampleAnalyses] | None:
        """The bead as planned with the recordings measured so far, and their frame tables
        (each written now from its rows); None when there is none yet."""
        if bead.experiment is None:
            return None
        tables, skipped = {}, {}
        for rec in bead.recordings:
            key = (bead.name, rec.name)
            whole = self.state.whole.get(key)
            folder = self.state.folders.get(key)
            if folder is not None and folder.incremental and folder.head is not None:
                if key in self.state.fresh:
                    outcome = folder.table(bead.out_dir)
                    self.state.fresh.discard(key)
                    if outcome.skipped is not None or outcome.write_error is not None:
                        self.state.fresh.add(key)  # not a table yet (no usable frame...)
                        continue
                if key not in self.state.fresh:
                    tables[rec.name] = live_table_path(bead.out_dir, rec)
            elif whole is not None:
                if whole.skipped is not None:
                    skipped[rec.name] = whole.skipped
                elif whole.table is not None and whole.table.is_file():
                    tables[rec.name] = whole.table
        if not tables:
            return None
        recs = tuple(r for r in bead.recordings if r.name in tables or r.name in skipped)
        return dataclasses.replace(bead, recordings=recs), SampleAnalyses(tables, skipped)

    def write_frames(self) -> None:
        """Rewrite the ``frames.csv`` of the beads with new rows (between two full updates:
        the rows' table costs little, the fit and the report more)."""
        plan = self.state.plan
        for bead in plan.samples if plan is not None else ():
            if bead.name in self.state.new_rows and (inputs := self._live_inputs(bead)):
                forget_sample_records(bead.out_dir)
                outputs.write_frames(*inputs)
        self.state.new_rows.clear()

    # -- the end -------------------------------------------------------------------------

    def finish(self) -> RunResult:
        """Hand the measured tables to the batch run's cache, then run it."""
        plan = plan_run(self.video_dir, out_dir=self.out_dir, options=self.options)
        for bead in plan.samples:
            if bead.experiment is None:
                continue
            for rec in bead.recordings:
                folder = self.state.folders.get((bead.name, rec.name))
                if folder is None or folder.head is None or not folder.incremental:
                    continue
                if len(folder.files) != len(folder.rows) or not _is_whole(folder):
                    continue
                path = cache_path(bead.out_dir, rec, recording_cache_key(rec, bead.experiment))
                if not path.is_file() and folder.write_table(path).skipped is None:
                    prune_cache(path)
        mark_complete(plan.out_dir)  # the batch run marks the folder again, as its own
        self.state.plan = plan
        return run_plan(plan)

    def show_final(self, result: RunResult, page: LivePage, show) -> None:
        """The page and the lines of the batch run's results (the page stops reloading)."""
        planned = {b.name: b for b in self.state.plan.samples}
        self.state.samples, self.state.waiting_since = {}, {}
        for outcome in result.samples:
            frames = None
            with contextlib.suppress(OSError, ValueError):
                frames = outputs.read_table(planned[outcome.name].out_dir / "frames.csv")
            view = sample_view(planned[outcome.name], outcome, frames, self.state.plan.out_dir)
            self.state.samples[outcome.name] = view
        self._show(page, show, final=True)


def _is_whole(folder: GrowingFolder) -> bool:
    """Whether the measured frames are every frame of the folder now, unchanged."""
    from sdt_pipeline.watch.settle import file_sig

    files = frame_files(folder.recording.path).frames
    return len(files) == len(folder.files) and all(
        file_sig(p) == s for p, s in zip(files, folder.files, strict=True)
    )
