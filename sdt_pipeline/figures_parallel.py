"""A report's figures rendered on two cores: half of them in a forked copy of this process.

After its fit a sample's report is this process's only work, and a report's figures (each in
PNG and the ``--figures`` formats) are most of it: on a machine with a second core free, a
child forked once the figures are drawn renders about half the work (the figures by their
axes), exactly as this process would (the same code on the same memory: the same bytes), and
hands the files' contents back through a pipe while this process renders the rest. The fork
is taken only where it is safe (:func:`can_fork`): Linux, no MPI (DOLFINx) loaded, two cores
this process may use, and no other thread alive but daemons that the caller vouches for (a
progress bar's monitor, asleep: the child takes no lock of theirs; it imports nothing, logs
nothing and warns nothing; the caller says whether one of its threads may be importing).
Whatever goes wrong in the child (it fails, dies or hangs past :data:`CHILD_TIMEOUT_S`), this
process renders its figures itself: the result never depends on the fork.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import pickle
import select
import signal
import sys
import threading
import warnings
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

from sdt_pipeline.figures import figure_formats

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["CHILD_TIMEOUT_S", "can_fork", "render_figures"]

#: How long this process waits for the forked child's figures before rendering them itself.
CHILD_TIMEOUT_S = 120.0


def can_fork() -> bool:
    """Whether a second core may render figures in a forked child (see the module docstring;
    the other threads alive are daemons)."""
    if sys.platform != "linux" or not hasattr(os, "fork") or "mpi4py" in sys.modules:
        return False
    me = threading.current_thread()
    if not all(t.daemon for t in threading.enumerate() if t is not me):
        return False
    return len(os.sched_getaffinity(0)) >= 2


def render_figures(
    figures: Mapping[str, Figure], formats: Iterable[str], *, fork: bool = True
) -> dict[str, dict[str, bytes]]:
    """Each figure's content in each of ``formats`` (:func:`~sdt_pipeline.figures.
    figure_formats`), by name in the order of ``figures``: about half of them rendered in a
    forked child when ``fork`` (the caller's threads allow it) and :func:`can_fork` (render
    inside :func:`~sdt_pipeline.figures.default_style`, as the figures were drawn)."""
    formats = tuple(formats)
    names = list(figures)
    theirs = _halves(figures)[1] if fork and len(names) > 1 and can_fork() else []
    for fmt in formats if theirs else ():  # the child imports nothing: the backends first
        importlib.import_module(f"matplotlib.backends.backend_{'agg' if fmt == 'png' else fmt}")
    child = _fork(figures, theirs, formats) if theirs else None
    if child is None:
        theirs = []
    try:
        out = {n: figure_formats(figures[n], formats) for n in names if n not in theirs}
    except BaseException:
        if child is not None:
            _stop(*child)
        raise
    got = _collect(*child) if child is not None else None
    for name in theirs:
        out[name] = got[name] if got is not None else figure_formats(figures[name], formats)
    return {name: out[name] for name in names}


def _halves(figures: Mapping[str, Figure]) -> tuple[list[str], list[str]]:
    """The figures' names in two groups of about the same cost (a figure's axes, its panels
    and secondary axes, measure it): the heaviest first, each to the lighter group."""
    groups: tuple[list[str], list[str]] = ([], [])
    loads = [0, 0]
    for name in sorted(figures, key=lambda n: -len(figures[n].axes)):
        k = int(loads[1] < loads[0])
        groups[k].append(name)
        loads[k] += len(figures[name].axes)
    return groups


def _fork(
    figures: Mapping[str, Figure], names: list[str], formats: tuple[str, ...]
) -> tuple[int, int] | None:
    """Fork a child rendering ``names``; (its pid, the pipe's end to read), or None."""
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
            data = pickle.dumps({n: figure_formats(figures[n], formats) for n in names})
            with os.fdopen(write_end, "wb") as pipe:
                pipe.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(write_end)
    return pid, read_end


def _collect(pid: int, read_end: int) -> dict[str, dict[str, bytes]] | None:
    """The child's figures, or None when it failed, died or hung (then it is killed)."""
    chunks: list[bytes] = []
    complete = False
    try:
        while select.select([read_end], [], [], CHILD_TIMEOUT_S)[0]:
            chunk = os.read(read_end, 1 << 20)
            if not chunk:
                complete = True
                break
            chunks.append(chunk)
    finally:
        os.close(read_end)
        if not complete:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
    if not complete or os.waitstatus_to_exitcode(status) != 0:
        return None
    try:
        return pickle.loads(b"".join(chunks))
    except (pickle.UnpicklingError, EOFError):
        return None


def _stop(pid: int, read_end: int) -> None:
    """End the child (this process failed meanwhile)."""
    os.close(read_end)
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
