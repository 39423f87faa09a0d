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
from dataclasses import dataclass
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
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan, plan_run
from sdt_pipeline.pipeline.run import RunIdentity, mark_complete
from sdt_pipeline.pipeline.sample import finish_sample
from sdt_pipeline.recordings import frame_files
from sdt_pipeline.watch.frames import GrowingFolder, live_table_path
from sdt_pipeline.watch.live import LivePage, make_report_refresh, sample_view
from sdt_pipeline.watch.measuring import BEHIND_S, Measuring, WatchState
from sdt_pipeline.watch.settle import SETTLE_S, Settler, file_sig
from sdt_pipeline.watch.workers import Workers

__all__ = [
    "FRAMES_S",
    "FULL_UPDATE_S",
    "TICK_S",
    "UPDATE_S",
    "Session",
    "WatchOptions",
    "hidden_from_terminal",
    "in_loop",
    "live_options",
]

log = logging.getLogger(__name__)

#: Seconds between two rewrites of the results, at least (more when an update takes longer).
UPDATE_S = 2.0
#: Seconds between two rewrites of frames.csv alone, at least (between full updates).
FRAMES_S = 0.5
#: Seconds the loop waits for file-system events before it looks again anyway.
TICK_S = 0.1
#: Seconds between two live updates that draw the figure files and every overlay, at least.
FULL_UPDATE_S = 30.0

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
        Seconds a file must stay unchanged before it is read (a PNG or JPEG that ends whole
        is read at once: :func:`~sdt_pipeline.watch.settle.ends_whole`).
    workers : int or None
        Processes that measure frames (0: this one); None:
        :data:`~sdt_pipeline.watch.workers.WATCH_WORKERS`, at most the cores this process
        may use.
    """

    until_idle_s: float | None = None
    update_s: float = UPDATE_S
    settle_s: float = SETTLE_S
    workers: int | None = None


def live_options(options: AnalyzeOptions) -> AnalyzeOptions:
    """The options of most live updates: no figure files, the best overlay only (drawing them
    all takes seconds of a core for big frames; the batch run at the end draws what
    ``options`` asks for)."""
    overlays = "none" if options.overlays == "none" else "best"
    return dataclasses.replace(options, figures=(), overlays=overlays)


class Session(Measuring):
    """The state of a watch: what is planned, measured and shown (:mod:`~sdt_pipeline.watch.follow`
    drives it)."""

    def __init__(
        self, video_dir: Path, out_dir: Path | None, options: AnalyzeOptions, watch, workers
    ):
        self.video_dir, self.options, self.watch = Path(video_dir), options, watch
        self.workers: Workers = workers
        self.out_dir = out_dir
        self.settler = Settler(watch.settle_s)
        self.state = WatchState(last_new=time.monotonic())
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

    # -- results -------------------------------------------------------------------------

    def start_update(
        self, run: RunIdentity, pool, *, full: bool = True
    ) -> concurrent.futures.Future | None:
        """Start rewriting the results of the beads that changed, in ``pool``'s thread (the
        frame tables written here first), while this thread goes on measuring; unless
        ``full``, without the figure files and with one overlay (:func:`live_options`)."""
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
        options = self.options if full else live_options(self.options)
        return pool.submit(context.run, self._finish_live, jobs, run, options)

    def _finish_live(self, jobs, run: RunIdentity, options: AnalyzeOptions) -> list:
        """Each bead's results from its frames measured so far (in the update thread)."""
        done = []
        for bead, live, analyses in jobs:
            forget_sample_records(bead.out_dir)  # no record vouches for these files any more
            outcome = finish_sample(live, analyses, options, run)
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

    files = frame_files(folder.recording.path).frames
    return len(files) == len(folder.files) and all(
        file_sig(p) == s for p, s in zip(files, folder.files, strict=True)
    )
