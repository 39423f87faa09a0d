"""The default fit's other laws, fitted on a second core while this process fits the first.

A bead's default fit (no law stated) fits neo-Hookean, then every other law, whose G0 and Γ
go into its errors (:func:`~sdt_pipeline.fit.laws.with_law_systematic`): three fits in a row,
~0.35 s on one core, while the second core is idle (the frames are measured by then).
:func:`fit_ahead` forks a child (:mod:`sdt_pipeline.forked`) that fits the laws between the
first and the last of :data:`solver.laws.LAWS` (Mooney–Rivlin, ~0.19 s) while this process
fits the first (neo-Hookean, ~0.06 s) and then the last (Gent, ~0.09 s); :meth:`LawsAhead.
take` hands the child's fits over. They are the same fits as this process's, bit for bit
(the same code on the same memory), but for what cannot pickle: each result's model curve
and contour (the law weighing reads only numbers). A child that fails leaves its laws to
this process: the result never depends on the fork. The child is forked only where BLAS runs
one thread (as the programs set it, :func:`~sdt_pipeline.measure.workers.one_blas_thread`):
with more, this process's and the child's BLAS threads share the two cores, and the three fits
took 0.45-0.6 s instead of 0.22 s (measured in a process that imported numpy first).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from sdt_pipeline.errors import FitError
from sdt_pipeline.fit.inputs import FitInputs, FitOptions, MeasuredSeries
from sdt_pipeline.fit.laws import FitOne, candidate_options, systematic_options
from sdt_pipeline.fit.result import FitResult
from sdt_pipeline.forked import Child, can_fork, fork_call
from sdt_pipeline.measure.workers import blas_on_one_thread
from solver.laws import LAWS

__all__ = ["LawsAhead", "ahead_laws", "fit_ahead"]


def ahead_laws() -> tuple[str, ...]:
    """The laws the child fits: those between the first and the last of ``LAWS``."""
    return tuple(LAWS)[1:-1]


@dataclass(frozen=True)
class LawsAhead:
    """Laws being fitted in a forked child (:func:`fit_ahead`)."""

    child: Child
    laws: tuple[str, ...]

    def take(self) -> dict[str, FitResult | FitError]:
        """The child's fits (or their :class:`FitError`) by law, without model curves and
        contours; empty when the child failed (this process fits them itself then)."""
        ok, got = self.child.result()
        return got if ok else {}


def fit_ahead(
    series: MeasuredSeries, inputs: FitInputs, options: FitOptions, *, fit_one: FitOne
) -> LawsAhead | None:
    """Start fitting :func:`ahead_laws` in a forked child, as
    :func:`~sdt_pipeline.fit.laws.with_law_systematic` would with ``options``; None where no
    fork is to be taken (:func:`~sdt_pipeline.forked.can_fork`, BLAS on one thread) or no law
    is left for it."""
    laws = ahead_laws()
    if not laws or not can_fork() or not blas_on_one_thread():
        return None
    auto = systematic_options(options)

    def fit_laws() -> dict[str, FitResult | FitError]:
        out: dict[str, FitResult | FitError] = {}
        for law in laws:
            try:
                r = fit_one(series, inputs, candidate_options(auto, law), suggest_law_auto=False)
                out[law] = replace(r, _predict=None, _contour=None)  # closures do not pickle
            except FitError as exc:
                out[law] = exc
        return out

    child = fork_call(fit_laws)
    return LawsAhead(child, laws) if child is not None else None
