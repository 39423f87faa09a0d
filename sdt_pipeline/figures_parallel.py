"""A report's figures rendered on two cores: half of them in a forked copy of this process.

After its fit a sample's report is this process's only work, and a report's figures (each in
PNG and the ``--figures`` formats) are most of it: on a machine with a second core free, a
child forked once the figures are drawn (:mod:`sdt_pipeline.forked`, where it is safe)
renders about half the work (the figures by their axes), exactly as this process would (the
same code on the same memory: the same bytes), and hands the files' contents back while this
process renders the rest. Whatever goes wrong in the child, this process renders its figures
itself: the result never depends on the fork. (Three processes, or the children drawing
their own figures, were measured no faster: each process then pays matplotlib's first-figure
costs of its own.)
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

from sdt_pipeline.figures import figure_formats
from sdt_pipeline.forked import Child, can_fork, fork_call

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["render_figures"]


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
            child.stop()
        raise
    ok, got = child.result() if child is not None else (False, None)
    for name in theirs:
        out[name] = got[name] if ok else figure_formats(figures[name], formats)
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
) -> Child | None:
    """A forked child rendering ``names`` (None: no fork could be made)."""
    return fork_call(lambda: {n: figure_formats(figures[n], formats) for n in names})
