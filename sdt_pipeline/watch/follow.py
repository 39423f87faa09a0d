"""``sdt-analyze DIR --watch``: follow a folder while a camera fills it, and end as a batch run.

The loop (:func:`watch_folder`), until Ctrl-C, ``stop`` or ``until_idle_s`` without new files:

1. wait for file-system events (``watchfiles``) or a short tick; plan the folder again
   (:func:`~sdt_pipeline.pipeline.plan_run`) when something else than a frame of a known frame
   folder changed (a new recording, a new bead, settings);
2. take the rows the measuring processes finished (:mod:`~sdt_pipeline.watch.workers`) and
   give them the settled frames not measured yet, the oldest first, a frame per job while the
   watch keeps up (:mod:`~sdt_pipeline.watch.frames`; a recording in one file, or a folder of
   no more frames than its head, is measured whole once it is settled and quiet, through the
   batch run's own code and cache); when frames wait longer than :data:`BEHIND_S`, say so, and
   say when it caught up (nothing is ever skipped);
3. rewrite ``frames.csv`` with the new rows (at most every :data:`FRAMES_S` seconds, and an
   eighth of a core's time);
4. at most every :data:`UPDATE_S` seconds (and no more than half the time, a sixth while
   frames wait to be measured), in a thread, rewrite each changed sample's results as a batch
   run would on the frames measured so far (``measurements.csv``, ``fit.json``,
   ``report.html``, ``summary.csv``: each atomically), then the live page and the terminal
   lines (:mod:`~sdt_pipeline.watch.live`); the figure files and every overlay (seconds of
   drawing) only every :data:`FULL_UPDATE_S` seconds and while nothing waits to be measured,
   one overlay otherwise.

At the end the measured tables go into the batch run's cache (when they are those of the
folder as it is then) and :func:`~sdt_pipeline.pipeline.run_plan` runs: the results are the
batch run's. A killed watch leaves every file whole (``INCOMPLETE`` says the folder is
mid-run) and its journals; the next watch resumes from them.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path

from sdt_pipeline.pipeline import outputs
from sdt_pipeline.pipeline.execute import RunResult
from sdt_pipeline.pipeline.plan import AnalyzeOptions, RunPlan
from sdt_pipeline.pipeline.preload import PRELOADED_MODULES
from sdt_pipeline.pipeline.run import RunIdentity, lock_output, mark_incomplete
from sdt_pipeline.watch.live import LivePage
from sdt_pipeline.watch.session import (
    FRAMES_S,
    FULL_UPDATE_S,
    TICK_S,
    Session,
    WatchOptions,
    in_loop,
)
from sdt_pipeline.watch.workers import Workers

__all__ = ["watch_folder"]

log = logging.getLogger(__name__)


def watch_folder(
    video_dir: str | Path,
    *,
    out_dir: str | Path | None = None,
    options: AnalyzeOptions | None = None,
    watch: WatchOptions | None = None,
    show: Callable[[list[str]], None] | None = None,
    stop: threading.Event | None = None,
) -> RunResult:
    """Follow ``video_dir`` while recordings land in it; end with a batch run.

    Parameters
    ----------
    video_dir : path
        As for :func:`~sdt_pipeline.pipeline.plan_run` (it may be empty at first).
    out_dir : path, optional
        Where results go; default ``video_dir/sdt_results``.
    options : AnalyzeOptions, optional
    watch : WatchOptions, optional
    show : callable, optional
        Called with the live lines (one per sample) after each update.
    stop : threading.Event, optional
        Set it to end the watch (as Ctrl-C does).

    Returns
    -------
    RunResult
        The batch run's, on the folder as it is at the end.

    Raises
    ------
    ConfigError
        ``video_dir`` is not a folder; or, at the end, what a batch run raises.
    OutputLockedError
        Another run writes into the output folder.
    """
    from sdt_pipeline.pipeline.plan import check_video_dir

    options, watch = options or AnalyzeOptions(), watch or WatchOptions()
    video_dir = check_video_dir(video_dir)
    out = Path(out_dir) if out_dir is not None else video_dir / "sdt_results"
    out.mkdir(parents=True, exist_ok=True)
    workers = Workers(watch.workers)
    _warm_up(workers)  # before the page says it is watching: a frame is measured as it lands
    session = Session(video_dir, out, options, watch, workers)
    stop = stop or threading.Event()
    with lock_output(out) as lock, contextlib.closing(workers):
        with in_loop():
            session.plan()
        planned = session.state.plan or RunPlan(video_dir, out, (), options)  # none yet
        run = RunIdentity.start(planned)
        outputs.remove_stale_temporaries(out)
        mark_incomplete(out, run, lock=lock)
        page = LivePage(out)
        try:
            _loop(session, run, page, show, stop, video_dir, out)
        except KeyboardInterrupt:
            log.warning("stopping (Ctrl-C): finishing the results as a batch run would")
        session.drain()
        log.debug("measuring: %s", session.cpu_words())
        result = session.finish()
        session.show_final(result, page, show)
    return result


def _warm_up(workers: Workers) -> None:
    """Start the measuring processes, and import what fitting and drawing need (seconds, the
    first time), now."""
    import importlib

    import watchfiles  # noqa: F401

    import sdt_pipeline.drop.recording  # noqa: F401 (a drop's frames need scipy)

    for name in PRELOADED_MODULES:
        importlib.import_module(name)
    workers.warm_up()


def _loop(session: Session, run, page, show, stop, video_dir: Path, out: Path) -> None:
    import watchfiles

    out_prefix = str(out.resolve())

    def wanted(change, path: str) -> bool:
        return not str(Path(path).resolve()).startswith(out_prefix)

    watcher = watchfiles.watch(
        video_dir,
        watch_filter=wanted,
        debounce=50,
        step=20,
        rust_timeout=int(1000 * TICK_S),
        yield_on_timeout=True,
        stop_event=stop,
    )
    next_update = next_frames = started = 0.0
    next_full = time.monotonic() + FULL_UPDATE_S
    with in_loop(), concurrent.futures.ThreadPoolExecutor(1, "sdt-watch-update") as pool:
        running = None
        for changes in watcher:
            _note_changes(session, changes)
            if not changes and running is None and _idle(session):
                break  # nothing new came in while it worked, nor since
            if session.state.replan:
                tic = time.monotonic()
                session.plan()
                log.debug("planned in %.2f s", time.monotonic() - tic)
            if n := session.measure():
                log.debug("%d frame(s) measured (%s)", n, session.cpu_words())
            session.behind_check()
            busy = bool(session.state.waiting_since or session.workers.busy())
            if running is not None and running.done():
                session.end_update(running.result(), run, page, show)
                took = time.monotonic() - started
                log.debug("results rewritten in %.2f s", took)
                # the fit and report take at most half the time, a sixth while frames wait (on a
                # busy machine a session's share of the cores is fixed: what they take, the
                # measuring waits for)
                next_update = time.monotonic() + max(session.watch.update_s, (1 + 5 * busy) * took)
                running = None
            now = time.monotonic()
            if session.state.new_rows and now >= next_frames:
                cpu = time.thread_time()
                session.write_frames()
                cpu = time.thread_time() - cpu
                log.debug("frames.csv written in %.2f s (%.2f s CPU)", time.monotonic() - now, cpu)
                # at most an eighth of a core, whatever the machine's load makes of the wall time
                next_frames = time.monotonic() + max(FRAMES_S, 8 * cpu)
            if running is None and session.state.dirty_beads and now >= next_update:
                full = now >= next_full and not busy  # the figures, every overlay: seldom
                next_full = now + FULL_UPDATE_S if full else next_full
                started, running = now, session.start_update(run, pool, full=full)
        if running is not None:
            session.end_update(running.result(), run, page, show)


def _note_changes(session: Session, changes) -> None:
    """Mark what the events concern: a frame of a known folder, or something to plan anew."""
    import watchfiles

    folders = {str(Path(f.recording.path)): f for f in session.state.folders.values()}
    files = set()
    if session.state.plan is not None:
        files = {str(Path(r.path)) for b in session.state.plan.samples for r in b.recordings}
    for change, path in changes:
        if change is watchfiles.Change.added:
            session.state.last_new = time.monotonic()
        parent = str(Path(path).parent)
        if parent in folders:
            session.state.changed.add(path)
            session.state.touched.add(parent)
        elif path not in files:
            session.state.replan = True


def _idle(session: Session) -> bool:
    limit = session.watch.until_idle_s
    if limit is None:
        return False
    quiet = time.monotonic() - session.state.last_new >= limit
    state = session.state
    return quiet and not (state.waiting_since or state.unsettled or state.dirty_beads)
