"""The strain-energy law of a fit: comparing the laws, and their verdict in the errors.

``law`` is a name of :data:`solver.laws.LAWS` or ``"auto"`` (checked in
:mod:`~sdt_pipeline.fit.law_options`). A law with a parameter uses its model table
(:func:`solver.load_law_table`); a parameter given in ``law_params`` is fixed (it must lie in
the table), one left out is fitted with G0 and Gamma (:class:`~sdt_pipeline.fit.models.LawModel`).

``auto`` (:func:`compare_laws`) fits every law and ranks them by Akaike's information criterion,
``AIC = chi² + 2 k`` with ``k`` the fitted parameters (``n ln(RSS/n) + 2 k`` without error
bars); the chi² of the comparison counts each point's error and the tables' accuracy
(:data:`TABLE_ACCURACY_D`) in quadrature, so that a misfit within what the tables can tell
(very precise data against a table's interpolation) does not pick a law. Laws within
:data:`AIC_INDISTINGUISHABLE` of the smallest AIC are not told apart by the data: the result
is then the simplest of them (the fewest parameters, the first in ``LAWS``), and half the
range of G0 and Gamma across them is added to the systematic errors as a model systematic.
Otherwise the law with the smallest AIC is reported. The verdict is one of the result's
warnings (in words) and the comparison is :attr:`FitResult.law_comparison`.

This module does not fit: :func:`compare_laws` is given the function that fits one law (the
``forward`` method's), so that the method can offer ``auto`` without a circular import.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Protocol

import numpy as np

import solver
from sdt_pipeline.errors import FitError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.index_bend import LOOKALIKE_WORDS, IndexBend, scaled_neo_hookean
from sdt_pipeline.fit.inputs import FitInputs, FitOptions, MeasuredSeries
from sdt_pipeline.fit.law_options import AUTO
from sdt_pipeline.fit.result import FitResult, LawComparison, LawFit
from sdt_pipeline.fit.systematics import ErrorPart
from solver.laws import LAWS

__all__ = [
    "AIC_INDISTINGUISHABLE",
    "TABLE_ACCURACY_D",
    "Prefit",
    "aic",
    "candidate_options",
    "compare_laws",
    "systematic_options",
    "with_law_systematic",
    "with_systematic",
]

#: Laws whose AIC is within this of the smallest are not told apart by the data (a
#: difference below 2 is "substantial support" for both, Burnham & Anderson).
AIC_INDISTINGUISHABLE = 2.0
#: The model tables' accuracy in d (what the builds check against fresh FE solves): added in
#: quadrature to the points' errors in the comparison's chi².
TABLE_ACCURACY_D = 1e-3

#: ``fit_one(series, inputs, options, suggest_law_auto=...) -> FitResult`` for one law.
FitOne = Callable[..., FitResult]


class Prefit(Protocol):
    """Candidate laws being fitted elsewhere (:class:`~sdt_pipeline.fit.law_ahead.LawsAhead`)
    with :func:`candidate_options`: their names, and their fits (or :class:`FitError`) by
    law once taken (a law missing there is fitted here)."""

    laws: tuple[str, ...]

    def take(self) -> Mapping[str, FitResult | FitError]: ...


def aic(result: FitResult) -> float:
    """Akaike's criterion of a fit: ``chi² + 2 k`` with the errors and the tables' accuracy
    in quadrature (weighted), ``n ln(RSS/n) + 2 k`` (not)."""
    k = result.n_used - result.dof
    if result.weighted:
        used = result.used
        var = result.aspect_ratio_err[used] ** 2 + TABLE_ACCURACY_D**2
        return float(np.sum(result.residuals[used] ** 2 / var)) + 2.0 * k
    n = result.n_used
    rss = max(result.chi2, 1e-300)
    return n * math.log(rss / n) + 2.0 * k


def compare_laws(
    series: MeasuredSeries,
    inputs: FitInputs,
    options: FitOptions,
    *,
    fit_one: FitOne,
    known: FitResult | None = None,
    judge_index: bool = True,
    prefit: Prefit | None = None,
) -> FitResult:
    """Fit every law, choose by AIC, and return the chosen law's fit with the comparison
    (see the module docstring). The candidates are fitted without the FE check; the chosen
    law is fitted again with its FE check when one is to run. ``known``: a fit of these data
    already made with a law without parameters, taken as that law's candidate (the same
    optimum; its FE check's findings leave G0, Gamma and the AIC as they are).
    ``judge_index``: when a law with a fitted parameter is chosen, fit neo-Hookean with a
    scale on d (:func:`~sdt_pipeline.fit.index_bend.scaled_neo_hookean`); when that fits as
    well, the verdict is a warning (``law_or_index``): the bend may be a wrong refractive
    index. ``prefit``: candidates being fitted elsewhere meanwhile (:class:`Prefit`), taken
    once the others are fitted."""
    by_law: dict[str, FitResult | FitError] = {}
    later = () if prefit is None else tuple(prefit.laws)
    for law in [law for law in LAWS if law not in later]:
        if known is not None and known.law == law and not LAWS[law].parameters:
            by_law[law] = known
            continue
        by_law[law] = _candidate(series, inputs, options, law, fit_one)
    if prefit is not None:  # the laws fitted elsewhere meanwhile, now that these are done
        taken = prefit.take()
        for law in later:
            by_law[law] = taken.get(law) or _candidate(series, inputs, options, law, fit_one)
    fits = [r for law in LAWS if isinstance(r := by_law[law], FitResult)]
    skipped = [f"{law} ({r})" for law in LAWS if isinstance(r := by_law[law], FitError)]
    if not fits:
        raise FitError(f"{series.source}: no law could be fitted: {'; '.join(skipped)}")
    crit = np.array([aic(r) for r in fits])
    delta = crit - crit.min()
    close = [r for r, dlt in zip(fits, delta, strict=True) if dlt < AIC_INDISTINGUISHABLE]
    chosen = min(close, key=lambda r: (r.n_used - r.dof, list(LAWS).index(r.law)))
    G0s = np.array([r.G0_Pa for r in close])
    Gammas = np.array([r.Gamma_N_m for r in close])
    spread_G0 = 0.5 * float(np.ptp(G0s))
    spread_Gamma = 0.5 * float(np.ptp(Gammas))
    verdict = _verdict(fits, delta, chosen.law, close, spread_G0, spread_Gamma, skipped)
    bend = None
    if judge_index and chosen.n_used - chosen.dof > 2:  # a law with a fitted parameter
        bend = scaled_neo_hookean(series, inputs, options, fit_one=fit_one, criterion=aic)
        bend = bend if bend is not None and bend.aic - crit.min() < AIC_INDISTINGUISHABLE else None
    comparison = LawComparison(
        fits=tuple(
            LawFit(result=r, n_fitted=r.n_used - r.dof, aic=float(a), delta_aic=float(dlt))
            for r, a, dlt in zip(fits, crit, delta, strict=True)
        ),
        chosen=chosen.law,
        indistinguishable=tuple(r.law for r in close),
        G0_spread_Pa=spread_G0,
        Gamma_spread_N_m=spread_Gamma,
        verdict=verdict,
    )
    run_check = options.fe_check if options.fe_check is not None else solver.fem_available()
    if run_check:  # the chosen law again, with its FE check (and the check's contours)
        final_options = replace(
            options, law=chosen.law, law_params=_own(chosen.law, options.law_params)
        )
        chosen = fit_one(series, inputs, final_options, suggest_law_auto=False)
    return _with_comparison(chosen, comparison, bend)


def _candidate(
    series: MeasuredSeries, inputs: FitInputs, options: FitOptions, law: str, fit_one: FitOne
) -> FitResult | FitError:
    """The candidate ``law``'s fit, or why it could not be fitted."""
    try:
        return fit_one(series, inputs, candidate_options(options, law), suggest_law_auto=False)
    except FitError as exc:
        return exc


def candidate_options(options: FitOptions, law: str) -> FitOptions:
    """The options :func:`compare_laws` fits the candidate ``law`` with (no FE check)."""
    return replace(options, law=law, law_params=_own(law, options.law_params), fe_check=False)


def systematic_options(options: FitOptions) -> FitOptions:
    """The options :func:`with_law_systematic` compares the laws with: only their G0, Gamma
    and AIC are read (no FE check, no intervals)."""
    return replace(options, law=AUTO, law_params={}, fe_check=False, intervals=False)


def _own(law: str, law_params: Mapping[str, float]) -> dict[str, float]:
    names = {p.name for p in LAWS[law].parameters}
    return {k: v for k, v in law_params.items() if k in names}


def _verdict(
    fits: list[FitResult],
    delta: np.ndarray,
    chosen: str,
    close: list[FitResult],
    spread_G0: float,
    spread_Gamma: float,
    skipped: list[str],
) -> str:
    """The comparison in words (one of the result's warnings)."""
    order = np.argsort(delta)
    ranking = ", ".join(f"{fits[i].law} {delta[i]:+.1f}" for i in order)
    not_fitted = f"; not fitted: {', '.join(skipped)}" if skipped else ""
    if len(close) > 1:
        names = ", ".join(r.law for r in close)
        return (
            f"the data cannot tell the elastic laws apart (ΔAIC < {AIC_INDISTINGUISHABLE:g}"
            f" among {names}; ΔAIC: {ranking}): the simplest, {chosen}, is reported, and the"
            f" spread across them (G0 ± {spread_G0:.2g} Pa, Gamma ±"
            f" {1e3 * spread_Gamma:.2g} mN/m) is included in the errors as a model"
            f" systematic{not_fitted}"
        )
    second = fits[order[1]] if len(order) > 1 else None
    margin = f" (ΔAIC to the next, {second.law}: {delta[order[1]]:.1f})" if second else ""
    return f"law comparison (AIC): {chosen} is preferred{margin}; ΔAIC: {ranking}{not_fitted}"


def _with_comparison(
    result: FitResult, comparison: LawComparison, bend: IndexBend | None = None
) -> FitResult:
    """The chosen law's fit with the comparison, its verdict and the model systematic."""
    dG0, dGamma = comparison.G0_spread_Pa, comparison.Gamma_spread_N_m
    found = _verdict_finding(comparison) if bend is None else _index_finding(comparison, bend)
    return replace(
        with_systematic(result, dG0, dGamma, found),
        law_comparison=comparison,
        systematic_parts=(
            *result.systematic_parts,
            ErrorPart("law", math.nan, math.nan, math.nan, dG0, dGamma),
        ),
    )


def _verdict_finding(comparison: LawComparison) -> Finding:
    """The comparison's verdict as a finding (informative: its spread is in the errors)."""
    if len(comparison.indistinguishable) > 1:
        short = "the laws are indistinguishable (model spread in the errors)"
        return Finding("laws_indistinguishable", "info", comparison.verdict, (), short)
    return Finding("law_chosen", "info", comparison.verdict, (), "law chosen by AIC")


def _index_off(bend: IndexBend) -> str:
    """How the index would be off (d is proportional to it): "1.4 % too low"."""
    return f"{abs(bend.scale - 1):.1%} too {'low' if bend.scale > 1 else 'high'}"


def _bend_words(bend: IndexBend, best_aic: float) -> str:
    return (
        f"neo-Hookean with every d multiplied by {bend.scale:.4f} ([optics] refractive_index"
        f" {_index_off(bend)}) fits at least as well (ΔAIC {bend.aic - best_aic:+.1f},"
        f" the factor counted), with G0 = {bend.G0_Pa:#.4g} Pa and Gamma ="
        f" {1e3 * bend.Gamma_N_m:#.4g} mN/m"
    )


def _chosen_aic(comparison: LawComparison) -> float:
    return next(f.aic for f in comparison.fits if f.result.law == comparison.chosen)


def _index_finding(comparison: LawComparison, bend: IndexBend) -> Finding:
    """The verdict when the chosen law's bend is also a wrong index's (a warning: which of
    the two it is, the data cannot tell, and G0 differs)."""
    message = (
        f"{comparison.verdict}; but {_bend_words(bend, _chosen_aic(comparison))}: the law's"
        f" parameter may be fitting a calibration error; {LOOKALIKE_WORDS}"
    )
    short = f"{comparison.chosen} chosen, or the refractive index {_index_off(bend)}"
    keys = ("model.law", "optics.refractive_index")
    return Finding("law_or_index", "warning", message, keys, short)


def with_law_systematic(
    result: FitResult,
    series: MeasuredSeries,
    inputs: FitInputs,
    options: FitOptions,
    *,
    fit_one: FitOne,
    prefit: Prefit | None = None,
) -> FitResult:
    """``result`` (one law's fit) with what the other laws say in its errors.

    Every law is fitted (:func:`compare_laws`, no FE check). A misfit (``result``'s
    ``law_inadequate`` finding, or another law better by :data:`AIC_INDISTINGUISHABLE` or
    more): the differences of G0 and Γ to the best law's fit are added in quadrature to the
    systematic errors as a model-misfit systematic, with a warning naming that law
    (``law_misfit``, suggesting ``--law auto``). Else half the range of G0 and Γ over the laws
    the data cannot tell from ``result``'s is added as a model systematic (``info``: the
    numbers stand with it). ``result`` unchanged when no law could be fitted. ``prefit``: as
    :func:`compare_laws`'s, fitted with :func:`systematic_options`.
    """
    # ``result`` is its own law's candidate
    auto = systematic_options(options)
    try:
        fits = compare_laws(
            series, inputs, auto, fit_one=fit_one, known=result, judge_index=False, prefit=prefit
        )
        fits = fits.law_comparison.fits
    except FitError:
        return result
    own = aic(result)
    top = min(fits, key=lambda f: f.aic)
    gain = own - top.aic
    inadequate = any(f.kind == "law_inadequate" for f in result.findings)
    if (inadequate and gain > 0) or gain >= AIC_INDISTINGUISHABLE:
        bend = scaled_neo_hookean(series, inputs, options, fit_one=fit_one, criterion=aic)
        close = bend is not None and bend.aic - top.aic < AIC_INDISTINGUISHABLE
        return _misfit(result, top, gain, bend if close else None)
    floor = min(own, top.aic)
    close = [f.result for f in fits if f.aic - floor < AIC_INDISTINGUISHABLE]
    dG0 = 0.5 * float(np.ptp([result.G0_Pa, *(r.G0_Pa for r in close)]))
    dGamma = 0.5 * float(np.ptp([result.Gamma_N_m, *(r.Gamma_N_m for r in close)]))
    if not (dG0 > 0 or dGamma > 0):
        return result
    names = ", ".join(sorted({r.law for r in close} - {result.law})) or result.law
    message = (
        f"the data cannot tell the {result.law} law from {names} (ΔAIC <"
        f" {AIC_INDISTINGUISHABLE:g}): half their spread (G0 ± {dG0:.2g} Pa, Gamma ±"
        f" {1e3 * dGamma:.2g} mN/m) is included in the errors as a model systematic; state the"
        " law ([model] law, --law) if it is known"
    )
    short = "the laws are indistinguishable (model spread in the errors)"
    found = Finding("laws_indistinguishable", "info", message, ("model.law",), short)
    return with_systematic(result, dG0, dGamma, found)


def with_systematic(result: FitResult, dG0: float, dGamma: float, found: Finding) -> FitResult:
    """``result`` with ``dG0``, ``dGamma`` added in quadrature to its systematic (and total)
    errors, and the finding that says why."""
    return replace(
        result,
        G0_sys_err_Pa=math.hypot(result.G0_sys_err_Pa, dG0),
        G0_err_Pa=math.hypot(result.G0_err_Pa, dG0),
        Gamma_sys_err_N_m=math.hypot(result.Gamma_sys_err_N_m, dGamma),
        Gamma_err_N_m=math.hypot(result.Gamma_err_N_m, dGamma),
        findings=(*result.findings, found),
    )


def _misfit(result: FitResult, top: LawFit, gain: float, bend: IndexBend | None) -> FitResult:
    """The model-misfit systematic: the differences to the best law's fit (a warning), with
    what else bends d(ω) so (and ``bend``, a scaled neo-Hookean fitting as well)."""
    r = top.result
    dG0, dGamma = abs(r.G0_Pa - result.G0_Pa), abs(r.Gamma_N_m - result.Gamma_N_m)
    params = "".join(f", {k} = {v:.3g}" for k, v in r.law_params.items())
    message = (
        f"model misfit: of the laws compared (--law auto), {top.law}{params} fits best (AIC"
        f" lower by {gain:.3g}) with G0 = {r.G0_Pa:.4g} Pa and Gamma = {r.Gamma_mN_m:.4g} mN/m;"
        f" the differences (G0 {dG0:.2g} Pa, Gamma {1e3 * dGamma:.2g} mN/m) are included in"
        " the systematic errors as a model-misfit systematic"
        + (f"; but {_bend_words(bend, top.aic)}" if bend is not None else "")
        + f"; {LOOKALIKE_WORDS}, then fit with --law auto"
    )
    short = f"model misfit in the errors ({top.law} fits better: check [optics], --law auto)"
    keys = ("model.law", "optics.refractive_index")
    found = Finding("law_misfit", "warning", message, keys, short)
    return with_systematic(result, dG0, dGamma, found)
