"""A bead's report figures drawn on the second core while its fit weighs the laws.

A bead's default fit (no law stated) fits neo-Hookean, then weighs the other laws into its
errors (:func:`~sdt_pipeline.fit.laws.with_law_systematic`, ~0.2 s): the weighing changes only
the errors and the findings, and the figures show only the data and the fitted curve. Once
the curve is final (the fit's ``on_curve``), :func:`start` forks a child
(:mod:`sdt_pipeline.forked`, where it is safe) that draws and renders every figure but the
last, while this process finishes the fit, the overlays and ``fit.json``, then draws and
renders the last one itself; the report takes the child's with :func:`pending`. Rendering
is most of a report's time (three figures in PNG and SVG: ~1.2 s of CPU, of which the last,
the offset and R0, ~0.45 s).

The child's figures are taken only for the bead they were started for, in the formats asked,
and when the report draws its figures from the same content, pickled byte for byte: else,
or when the child failed, this process draws them. The files never depend on the fork.
"""

from __future__ import annotations

import pickle
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from sdt_pipeline import report
from sdt_pipeline.figures import default_style
from sdt_pipeline.figures_parallel import render_figures
from sdt_pipeline.forked import Child, can_fork, fork_call

__all__ = ["FiguresAhead", "discard", "pending", "start"]


@dataclass(frozen=True)
class FiguresAhead:
    """Figures of a bead's report being drawn in a forked child (:func:`start`)."""

    out_dir: Path
    content: report.BeadReport
    names: tuple[str, ...]
    formats: tuple[str, ...]
    child: Child

    def take(self) -> dict[str, dict[str, bytes]]:
        """The content of each of :attr:`names` by format (:func:`~sdt_pipeline.figures.
        figure_formats`): the child's, or drawn here when the child failed."""
        ok, got = self.child.result()
        return got if ok else _render(self.content, self.names, self.formats)


# The figures started and not yet taken: at most one (a run finishes its samples one by one).
_pending: list[FiguresAhead] = []


def start(out_dir: Path, content: report.BeadReport, formats: Iterable[str]) -> None:
    """Start drawing the figures of ``content`` (a bead's report, ``out_dir`` its folder) but
    the last, in ``formats``, in a forked child, where :func:`~sdt_pipeline.forked.can_fork`
    (else nothing is started). Figures started earlier and not taken are discarded."""
    discard()
    names = report.bead_figure_names(content)[:-1]
    if not names or not can_fork():
        return
    formats = tuple(formats)
    child = fork_call(lambda: _render(content, names, formats))
    if child is not None:
        _pending.append(FiguresAhead(out_dir, content, names, formats, child))


def pending(
    out_dir: Path, content: report.BeadReport, formats: Iterable[str]
) -> FiguresAhead | None:
    """The figures started for the report of ``out_dir`` when they are drawn from
    ``content`` in ``formats``, else None (figures started for anything else are
    discarded)."""
    ahead = _pending.pop() if _pending else None
    if ahead is None:
        return None
    same = ahead.out_dir == out_dir and ahead.formats == tuple(formats)
    if same and pickle.dumps(ahead.content) == pickle.dumps(content):
        return ahead
    ahead.child.stop()
    return None


def discard() -> None:
    """End the children of figures started and not taken (the bead failed meanwhile)."""
    while _pending:
        _pending.pop().child.stop()


def _render(
    content: report.BeadReport, names: tuple[str, ...], formats: tuple[str, ...]
) -> dict[str, dict[str, bytes]]:
    with default_style():  # in this process: the caller is the child, or its stand-in
        return render_figures(report.bead_figures(content, names), formats, fork=False)
