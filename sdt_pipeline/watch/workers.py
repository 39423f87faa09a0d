"""The watch's measuring processes: frames measured in worker processes while the watch's own
process lists the folder, writes ``frames.csv`` and rewrites the fit and the report.

A :class:`Workers` takes :class:`~sdt_pipeline.watch.frames.Job` s (each a recording's head,
or a span of its later frames) and gives their rows back per recording in the order they were
submitted (:meth:`Workers.ready`), with the CPU time the measuring took (what a frame costs,
whatever the load on the machine). Several jobs of one recording may be measured at once: a
frame's row depends only on its pixels and the head's axis.
"""

from __future__ import annotations

import collections
import concurrent.futures
import logging
import os
import time
from collections.abc import Hashable

from sdt_pipeline.forked import usable_cores
from sdt_pipeline.measure.spans import SpanRows
from sdt_pipeline.measure.workers import start_worker, worker_pool
from sdt_pipeline.watch.frames import Job

__all__ = ["WATCH_WORKERS", "Workers", "measure_job"]

log = logging.getLogger(__name__)

#: Worker processes that measure frames (at most the cores this process may use).
WATCH_WORKERS = 2


def _start() -> None:
    """A worker's set-up, and the slow imports a drop's frames need (pandas, scipy's special
    functions) before the first frame."""
    start_worker()
    import pandas  # noqa: F401
    import scipy.special  # noqa: F401


def _warm() -> int:
    return os.getpid()


def measure_job(job: Job) -> tuple[SpanRows, float]:
    """A job's rows and the CPU seconds this process spent measuring them."""
    cpu = time.process_time()
    result = job.run()
    return result, time.process_time() - cpu


class Workers:
    """Worker processes (``n`` of them; 0: each job is measured in this process when it is
    submitted) and the jobs each recording has with them.

    Attributes
    ----------
    n : int
    cpu_s : float
        CPU seconds spent measuring the frames taken so far.
    frames : int
        Frames taken so far (:meth:`ready`).
    """

    def __init__(self, n: int | None = None):
        self.n = min(WATCH_WORKERS, usable_cores()) if n is None else n
        self.cpu_s, self.frames = 0.0, 0
        self._jobs: dict[Hashable, collections.deque] = {}
        self._pool = None
        if self.n > 0:
            self._pool = worker_pool(self.n, initializer=_start)

    def warm_up(self) -> None:
        """Start every worker (imports: seconds, the first time), and wait for them."""
        if self._pool is not None:
            futures = [self._pool.submit(_warm) for _ in range(self.n)]
            concurrent.futures.wait(futures)

    def close(self) -> None:
        """Stop the workers (what they measure is dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        self._jobs.clear()

    def busy(self) -> int:
        """Jobs submitted and not taken yet."""
        return sum(len(q) for q in self._jobs.values())

    def room(self) -> bool:
        """Whether another job may be submitted now (one more than the workers: none waits
        idle for the next look at the folder)."""
        return self.busy() < max(self.n, 1) + 1

    def queued(self, key: Hashable) -> int:
        """Frames of ``key``'s recording submitted and not taken yet."""
        return sum(job.stop - job.start for job, _ in self._jobs.get(key, ()))

    def submit(self, key: Hashable, job: Job) -> None:
        """Measure ``job`` (``key``: its recording)."""
        future = None
        if self._pool is not None:
            try:
                future = self._pool.submit(measure_job, job)
            except concurrent.futures.BrokenExecutor as exc:
                log.warning("the measuring processes failed (%s): measuring in the watch's", exc)
                self._pool = None
        if future is None:
            future = concurrent.futures.Future()
            future.set_result(measure_job(job))
        self._jobs.setdefault(key, collections.deque()).append((job, future))

    def ready(self, key: Hashable) -> list[tuple[Job, SpanRows]]:
        """``key``'s measured jobs, in the order they were submitted (up to the first one not
        done yet)."""
        queue, out = self._jobs.get(key), []
        while queue and queue[0][1].done():
            job, future = queue.popleft()
            try:
                result, cpu = future.result()
            except Exception as exc:  # a worker died (killed, out of memory): measured here
                log.warning("a measuring process failed (%s): measuring in the watch's", exc)
                result, cpu = measure_job(job)
            self.cpu_s += cpu
            self.frames += job.stop - job.start
            out.append((job, result))
        return out

    def wait(self, timeout_s: float) -> None:
        """Wait until a recording's next job is done (at most ``timeout_s``)."""
        futures = [q[0][1] for q in self._jobs.values() if q]
        if futures:
            concurrent.futures.wait(
                futures, timeout=max(timeout_s, 0.0), return_when=concurrent.futures.FIRST_COMPLETED
            )

    def forget(self, key: Hashable) -> None:
        """Drop ``key``'s jobs (its folder is measured otherwise now)."""
        for _, future in self._jobs.pop(key, ()):
            future.cancel()
