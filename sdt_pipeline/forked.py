"""Work done on a second core by a forked copy of this process, its result handed back pickled.

After the frame stage, a run's fit and report are this process's only work and leave the
second core idle: a child forked from this process has every module, table and figure style
already loaded and computes exactly what this process would (the same code on the same memory:
the same bits), and hands the result back through a pipe while this process does the rest.

The fork is taken only where it is safe (:func:`can_fork`): Linux, no MPI (DOLFINx) loaded,
two cores this process may use, and no other thread alive but daemons (a progress bar's
monitor, a standard error relay, asleep or in a system call: the child takes no lock of
theirs; it logs nothing and warns nothing), none of them inside :func:`no_fork_meanwhile`
(a thread importing modules: the child would find the import locks taken). Whatever goes wrong in
the child (it raises, dies or hangs past :data:`CHILD_TIMEOUT_S`), :meth:`Child.result` says
so and the caller does the work itself: a result never depends on the fork.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import select
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["CHILD_TIMEOUT_S", "Child", "can_fork", "fork_call", "no_fork_meanwhile", "usable_cores"]

#: How long :meth:`Child.result` waits for the child before the caller does the work itself.
CHILD_TIMEOUT_S = 120.0

# How many threads are inside no_fork_meanwhile() now.
_holding = [0]
_holding_lock = threading.Lock()


@contextlib.contextmanager
def no_fork_meanwhile() -> Iterator[None]:
    """No fork while the calling thread runs inside (it may hold locks a child would need:
    a background import's)."""
    with _holding_lock:
        _holding[0] += 1
    try:
        yield
    finally:
        with _holding_lock:
            _holding[0] -= 1


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system says, else all)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether a second core may take work in a forked child (see the module docstring)."""
    if sys.platform != "linux" or not hasattr(os, "fork") or "mpi4py" in sys.modules:
        return False
    me = threading.current_thread()
    if _holding[0] or not all(t.daemon for t in threading.enumerate() if t is not me):
        return False
    return usable_cores() >= 2


class Child:
    """A forked child computing one value (:func:`fork_call`)."""

    def __init__(self, pid: int, read_end: int) -> None:
        self._pid, self._read_end = pid, read_end
        self._done = False

    def result(self, timeout_s: float = CHILD_TIMEOUT_S) -> tuple[bool, Any]:
        """``(True, value)`` once the child has sent it, or ``(False, None)`` when it failed,
        died or hung past ``timeout_s`` (then it is killed). Called once."""
        chunks: list[bytes] = []
        complete = False
        try:
            while select.select([self._read_end], [], [], timeout_s)[0]:
                chunk = os.read(self._read_end, 1 << 20)
                if not chunk:
                    complete = True
                    break
                chunks.append(chunk)
        finally:
            status = self._end(kill=not complete)
        if not complete or os.waitstatus_to_exitcode(status) != 0:
            return False, None
        try:
            return True, pickle.loads(b"".join(chunks))
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            return False, None

    def stop(self) -> None:
        """End the child (the caller failed meanwhile, or needs its value no more)."""
        if not self._done:
            self._end(kill=True)

    def _end(self, *, kill: bool) -> int:
        self._done = True
        os.close(self._read_end)
        if kill:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self._pid, signal.SIGKILL)
        return os.waitpid(self._pid, 0)[1]


def fork_call(fn: Callable[[], Any]) -> Child | None:
    """``fn()`` computed in a forked child (:class:`Child`), or None when no child could be
    forked; the caller checks :func:`can_fork` first. ``fn``'s value must pickle."""
    read_end, write_end = os.pipe()
    try:
        with warnings.catch_warnings():  # "multi-threaded": the daemons of can_fork()
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
    except OSError:
        os.close(read_end)
        os.close(write_end)
        return None
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.close(read_end)
            logging.disable(logging.CRITICAL)  # no log handler (nor its lock) in the child
            warnings.simplefilter("ignore")
            data = pickle.dumps(fn())
            with os.fdopen(write_end, "wb") as pipe:
                pipe.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(write_end)
    return Child(pid, read_end)
