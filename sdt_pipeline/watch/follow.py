"""``sdt-analyze DIR --watch``: follow a folder while a camera fills it, and end as a batch run.

The loop (:func:`watch_folder`), until Ctrl-C, ``stop`` or ``until_idle_s`` without new files:

1. wait for file-system events (``watchfiles``) or a short tick; plan the folder again
   (:func:`~sdt_pipeline.pipeline.plan_run`) when something else than a frame of a known frame
   folder changed (a new recording, a new bead, settings);
2. measure the settled frames not measured yet (:mod:`~sdt_pipeline.watch.frames`; a recording
   in one file, or a folder of no more frames than its head, is measured whole once it is
   settled, through the batch run's own code and cache) for at most :data:`MEASURE_SLICE_S` at
   a time, the oldest work first; when frames wait longer than :data:`BEHIND_S`, say so, and
   say when it caught up (nothing is ever skipped);
3. at most every :data:`UPDATE_S` seconds (and no more than half the time, a quarter while
   frames wait to be measured: the fit and report need seconds for big frames), rewrite each
   changed bead's results as a batch run would on the frames measured so far (``frames.csv``,
   ``measurements.csv``, ``fit.json``, ``report.html``, overlays, ``summary.csv``: each
   atomically), then the live page and the terminal lines (:mod:`~sdt_pipeline.watch.live`).

At the end the measured tables go into the batch run's cache (when they are those of the
folder as it is then) and :func:`~sdt_pipeline.pipeline.run_plan` runs: the results are the
batch run's. A killed watch leaves every file whole (``INCOMPLETE`` says the folder is
mid-run) and its journals; the next watch resumes from them.
"""

from __future__ import annotations

import concurrent.futures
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
    MEASURE_SLICE_S,
    TICK_S,
    Session,
    WatchOptions,
    in_loop,
)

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
    _warm_up()  # before the page says it is watching: a frame is then measured as it lands
    session = Session(video_dir, out, options, watch)
    stop = stop or threading.Event()
    with lock_output(out) as lock:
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
        result = session.finish()
        session.show_final(result, page, show)
    return result


def _warm_up() -> None:
    """Import what measuring, fitting and drawing need (seconds, the first time), now."""
    import importlib

    import watchfiles  # noqa: F401

    import sdt_pipeline.drop.recording  # noqa: F401 (a drop's frames need scipy)

    for name in PRELOADED_MODULES:
        importlib.import_module(name)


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
            tic = time.monotonic()
            if n := session.measure(MEASURE_SLICE_S):
                log.debug("measured %d frame(s) in %.2f s", n, time.monotonic() - tic)
            session.behind_check()
            if running is not None and running.done():
                session.end_update(running.result(), run, page, show)
                took = time.monotonic() - started
                log.debug("results rewritten in %.2f s", took)
                # the fit and report take at most half a core, a quarter while frames wait
                share = 3.0 if session.state.waiting_since else 1.0
                next_update = time.monotonic() + max(session.watch.update_s, share * took)
                running = None
            now = time.monotonic()
            if session.state.new_rows and now >= next_frames:
                session.write_frames()
                log.debug("frames.csv written in %.2f s", time.monotonic() - now)
                next_frames = time.monotonic() + max(FRAMES_S, 4 * (time.monotonic() - now))
            if running is None and session.state.dirty_beads and now >= next_update:
                started = now
                running = session.start_update(run, pool)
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
