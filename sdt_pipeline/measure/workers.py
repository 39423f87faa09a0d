"""The frame stage's worker processes: how many, and started before the run needs them.

A worker takes ~0.4 s of CPU to start (an interpreter, numpy, OpenCV, the frame stage's
modules). Started when the frame stage begins, it measures nothing for that long while this
process measures alone; ``sdt-analyze`` therefore starts its workers first thing
(:func:`start_early`), while this process imports the pipeline and the fit and plans the run
on the other core, and the frame stage takes them (:func:`take_early`) already up. A run that
needs no worker (every recording cached, too few frames, a failure before the frame stage)
leaves them to :func:`discard_early`.

This module imports nothing of the frame stage itself: the workers do, as they start
(:func:`start_worker`), but for the edge model's tables, which a program that forks its
workers builds first (:func:`worker_pool`).

A worker's standard error (a decoder's native messages) belongs in the run's log, to which
``sdt-analyze`` points its own standard error once the run starts: workers started before
that write into a pipe instead, whose lines this process keeps until the frame stage takes
the workers, then writes to its standard error (the log by then), as it does with all that
follows (:class:`_Relay`).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Callable

from sdt_pipeline.forked import can_fork, usable_cores

__all__ = [
    "BLAS_THREAD_VARS",
    "PARENT_POLL_S",
    "blas_on_one_thread",
    "can_fork_workers",
    "cores_busy",
    "default_jobs",
    "discard_early",
    "one_blas_thread",
    "start_early",
    "start_worker",
    "take_early",
    "worker_pool",
]

# The pools started early, with their ``jobs`` and their standard error's relay (at most one).
_early: list[tuple[int, concurrent.futures.ProcessPoolExecutor, _Relay]] = []


def default_jobs() -> int:
    """The default of ``sdt-analyze --jobs``: three quarters of the cores this process may use,
    rounded up (two on two cores), or 1 when other work already keeps them all busy
    (:func:`cores_busy`).

    Each process keeps about 1.3 cores busy: it decodes in a thread (a third of the measuring's
    time on a full-size colour MJPG frame) while it measures the current frame: one process
    leaves most of a second core idle, which a worker fills. On busy cores a worker only adds
    its start (the kernel shares the cores between sessions, not between their threads;
    measured with ``benchmarks/bench_pipeline.py``). A run of fewer frames than
    :data:`~sdt_pipeline.pipeline.frame_tasks.MIN_POOL_FRAMES` stays in this process whatever
    ``jobs``.
    """
    count = usable_cores()
    return 1 if cores_busy(count) else max(1, math.ceil(3 * count / 4))


def cores_busy(count: int) -> bool:
    """Whether other work keeps all ``count`` cores busy, over the last minute (a load average of
    at least ``count``) and now (at least ``count`` tasks running besides this process, where
    the system says: Linux's ``/proc/loadavg``). The average alone lags by a minute: right
    after a run (a benchmark's, or the same user's previous one) it said busy on idle cores,
    and the next run measured alone, up to twice as long."""
    try:
        load = os.getloadavg()[0]
    except OSError:  # no load average on this system
        return False
    running = _running_now()
    return load >= count and (running is None or running - 1 >= count)


def _running_now() -> int | None:
    """The tasks running or runnable now, this process's included (``/proc/loadavg``'s fourth
    field, ``running/total``), or None where the system does not say."""
    try:
        with open("/proc/loadavg", encoding="ascii") as f:
            return int(f.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return None


#: How often a worker looks whether the process that started it is still there (s).
PARENT_POLL_S = 1.0


def start_worker() -> None:
    """Set up a worker process of the frame stage: its modules imported and the edge model's
    tables built (while it waits for its first recording), one thread for OpenCV's own loops
    (the workers share the cores; each already decodes in a thread of its own), and a watch
    on the process that started it: a pool's worker waits for tasks on a pipe whose other end
    it holds itself, so a program killed outright (SIGKILL, SIGTERM) would leave it waiting
    for ever."""
    import cv2

    import sdt_pipeline.measure.spans  # noqa: F401  (the frame stage, before its first task)
    from sdt_pipeline.image.edge_model import build_tables

    build_tables()  # ~0.1 s its first fit would spend (the run is still planning meanwhile)
    cv2.setNumThreads(1)
    parent = os.getppid()
    threading.Thread(target=_watch_parent, args=(parent,), name="sdt-parent", daemon=True).start()


def _watch_parent(parent: int) -> None:
    """End this process once its parent is gone (it is then another process's child)."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


#: The BLAS libraries' thread counts (one thread each where processes share the cores).
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def blas_on_one_thread() -> bool:
    """Whether BLAS was told to run one thread (every variable of :data:`BLAS_THREAD_VARS` is
    1, as :func:`one_blas_thread` sets them)."""
    return all(os.environ.get(name) == "1" for name in BLAS_THREAD_VARS)


def one_blas_thread() -> None:
    """One BLAS thread in the processes started from now on, and in this one when numpy is
    not imported yet (values already in the environment are kept): the frame stage's
    linear algebra is small matrices, in several processes and threads at once, and
    OpenBLAS's idle threads would wait spinning on the cores the rest needs."""
    for name in BLAS_THREAD_VARS:
        os.environ.setdefault(name, "1")


def worker_pool(
    n_workers: int, *, initializer: Callable[[], None] = start_worker, fork: bool = False
) -> concurrent.futures.ProcessPoolExecutor:
    """``n_workers`` worker processes (started as tasks come), each set up by ``initializer``.

    "spawn": workers start clean, without this process's threads (a progress bar, a preload)
    or MPI state; one BLAS thread each (:func:`one_blas_thread`: they share the cores).
    ``fork``: forked instead where :func:`can_fork_workers` (a program's first step, before it
    has any thread, open file or lock: the worker has this process's modules already, and is
    ready after ~0.15 s of CPU instead of ~0.45 s, measured on a bead's run), the edge model's
    tables built first (this process needs them too: built once, not once in each).
    """
    one_blas_thread()
    method = "fork" if fork and can_fork_workers() else "spawn"
    if method == "fork":  # built once, here: the workers have them from this process
        from sdt_pipeline.image.edge_model import build_tables

        build_tables()
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=n_workers,
        mp_context=multiprocessing.get_context(method),
        initializer=initializer,
    )


def can_fork_workers() -> bool:
    """Whether workers may be forked from this process: no other thread at all (a worker goes
    on running this process's code), and where :func:`sdt_pipeline.forked.can_fork` (Linux, no
    MPI)."""
    return threading.active_count() == 1 and can_fork()


def _ready() -> None:
    """A task that only makes a worker start."""


class _Relay:
    """The standard error of workers started early: a pipe, read in a daemon thread that keeps
    what arrives until :meth:`release`, then writes it, and all that follows, to this
    process's file descriptor 2 (where it points at the time: the run's log)."""

    def __init__(self) -> None:
        self.read_fd, self.write_fd = os.pipe()
        self._held: list[bytes] | None = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="sdt-worker-stderr", daemon=True)

    @contextlib.contextmanager
    def as_stderr(self):
        """File descriptor 2 is the pipe meanwhile (what the workers started then inherit)."""
        saved = os.dup(2)
        os.dup2(self.write_fd, 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(self.write_fd)  # the workers hold it now: EOF once they have ended
            self._thread.start()

    def _run(self) -> None:
        while chunk := os.read(self.read_fd, 1 << 16):
            with self._lock:
                if self._held is not None:
                    self._held.append(chunk)
                    continue
            _write(chunk)
        os.close(self.read_fd)

    def release(self) -> None:
        """Write what was kept, and from now on what arrives, to file descriptor 2."""
        with self._lock:
            held, self._held = self._held or [], None
        for chunk in held:
            _write(chunk)


def _write(chunk: bytes) -> None:
    with contextlib.suppress(OSError):  # no standard error left to write to
        os.write(2, chunk)


def start_early(jobs: int, *, fork: bool = False) -> None:
    """Start the ``jobs - 1`` workers of a run now, for :func:`take_early` (nothing when
    ``jobs`` is 1 or workers were started already); ``fork``: as :func:`worker_pool`'s."""
    if jobs <= 1 or _early:
        return
    pool, relay = worker_pool(jobs - 1, fork=fork), _Relay()
    with relay.as_stderr():
        for _ in range(jobs - 1):  # each task the pool cannot give an idle worker starts one
            pool.submit(_ready)
    _early.append((jobs, pool, relay))


def take_early(jobs: int) -> concurrent.futures.ProcessPoolExecutor | None:
    """The workers :func:`start_early` started, when they are ``jobs - 1`` (else they are
    discarded, and None); what they wrote to standard error so far is written to this
    process's now (the run's log)."""
    if not _early:
        return None
    started, pool, relay = _early.pop()
    relay.release()
    if started == jobs:
        return pool
    pool.shutdown(wait=False, cancel_futures=True)
    return None


def discard_early() -> None:
    """End the workers started early and not taken (a worker still starting finishes its
    start first), so that none is left running after the run (and the program can end
    without tearing the interpreter down: :func:`~sdt_pipeline.cli._common.exit_process`);
    what they wrote is written to standard error."""
    while _early:
        _, pool, relay = _early.pop()
        pool.shutdown(wait=True, cancel_futures=True)
        relay.release()
