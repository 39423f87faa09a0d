"""The strain-energy law of a contour fit: one law (its parameter fixed or fitted), or all.

Mooney–Rivlin and Gent change the outline at equal d (at one speed already: the neo-Hookean
outline fitted to a Mooney–Rivlin bead of c2 = 0.3 leaves residuals correlated along the
outline and a larger scatter). A law's parameter left free is fitted by a profile: the contour
fit at nodes of the parameter's table coordinate ``q``, then a bounded scalar minimisation of
the residual sum of squares around the best node; its error is where chi² (the residuals over
the best fit's scatter, ``tau`` included) rises by 1, and G0, beta and R0, which follow the
parameter along the profile, gain its error times their slope (``sys["law_parameter"]``).

``law="auto"`` (:func:`choose_law`) fits every law and ranks them by AIC, ``chi² + 2 k``, with
chi² on the scatter of the best-fitting law and ``k`` the shared parameters (3, plus the law's
parameter); as in the d-series fit (:mod:`sdt_pipeline.fit.laws`), laws within
:data:`~sdt_pipeline.fit.laws.AIC_INDISTINGUISHABLE` are not told apart and the simplest is
reported. How many speeds a law needs: one, when its parameter is fixed; one for a free
parameter as well when the outline is deformed enough (d >~ 2.5), the profile's error saying
how well.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

import solver
from sdt_pipeline.errors import FitError, FitInputError
from sdt_pipeline.fit import law_options, laws
from sdt_pipeline.fit.contour import MISFIT_WARN_PX, OutlineFit, fit_outlines
from solver.law_table import LAW_GRIDS, LawTableSlice
from solver.laws import LAWS

__all__ = [
    "LAW_MISFIT_GAIN_PX",
    "PATTERN_FLOOR_PX",
    "LawCandidate",
    "choose_law",
    "fit_law",
    "laws_untold_why",
    "shape_tells_laws",
    "source_of",
]

#: Nodes of the profile over a free law parameter (fractions of its coordinate's range).
_PROFILE_NODES = (0.0, 0.25, 0.5, 0.75, 1.0)
#: How much a law must lower the outline's shape misfit (px) to be told apart from a simpler
#: one, and the band of a free parameter's profile within which its values are not told
#: apart. The edge model's own residual pattern (pixel-locking, the rim) moves the misfit by
#: about 0.01 px, which a free c2 absorbs: on our own renders of neo-Hookean beads at one
#: speed the outline "preferred" Mooney-Rivlin c2 = 0.2-0.3 (misfit 0.0095 -> 0.0024 px, ΔAIC
#: 15-21) with G0 36-66 % high at 4-5 σ (found by a new-user trial).
LAW_MISFIT_GAIN_PX = 0.02
#: A shape misfit above this (px) is a residual pattern, not white scatter: the AIC's
#: per-point chi² then over-weighs what a law's parameter absorbs of it (white residuals, as
#: a law's own outline under a described edge, leave 0 here and the AIC decides).
PATTERN_FLOOR_PX = 0.005


@dataclass(frozen=True, eq=False)
class LawCandidate:
    """One law fitted to the outlines.

    Attributes
    ----------
    law : str
    source : object
        The model (solver units) at the law's parameter.
    name : str
        The model's name (``fe-table``, ``fe-table-<law>``).
    law_params, law_params_err : dict
        The parameter's value (fixed or fitted) and its error (nan when fixed).
    fit : OutlineFit
    n_fitted : int
        Shared parameters fitted (3, or 4 with the law's parameter; the edge offsets, when
        fitted, count in :attr:`n_aic`).
    """

    law: str
    source: object
    name: str
    law_params: dict
    law_params_err: dict
    fit: OutlineFit
    n_fitted: int

    @property
    def n_aic(self) -> int:
        """The parameters the AIC counts: :attr:`n_fitted` and the edge offsets if fitted."""
        return self.n_fitted + (2 if self.fit.edge_offsets_fitted else 0)


def _profile(table, speeds, fit_kwargs, start0=None) -> tuple[float, float, OutlineFit]:
    """The best coordinate q of a law's free parameter, its error, and the fit there; the
    nodes fitted in turn, each from the previous one's optimum (the first from ``start0``, a
    neo-Hookean optimum: the parameter's lower end is neo-Hookean, or from a start search)."""
    from scipy.optimize import minimize_scalar

    lo, hi = table.q_range
    cache: dict[float, OutlineFit] = {}

    def fit_at(q: float, start=None) -> OutlineFit:
        q = float(np.clip(q, lo, hi))
        if q not in cache:
            cache[q] = fit_outlines(
                speeds, source=LawTableSlice(table, q), start=start, **fit_kwargs
            )
        return cache[q]

    nodes = [lo + f * (hi - lo) for f in _PROFILE_NODES]
    fits, prev = [], start0
    for q in nodes:
        fits.append(fit_at(q, prev))
        prev = fits[-1]
    i = int(np.argmin([f.rss_px2 for f in fits]))
    a, b = nodes[max(i - 1, 0)], nodes[min(i + 1, len(nodes) - 1)]
    start = fits[i]
    res = minimize_scalar(
        lambda q: fit_at(q, start).rss_px2,
        bounds=(a, b),
        method="bounded",
        options={"xatol": 1e-3 * (hi - lo)},
    )
    q = float(res.x) if res.fun < fits[i].rss_px2 else nodes[i]
    best = fit_at(q, start)
    # chi² = rss / (s² tau); q error where it rises by 1 (parabola through neighbours)
    scale = best.rms_px**2 * best.tau
    h = 0.02 * (hi - lo)
    qs = [min(max(q - h, lo), hi - 2 * h), None, None]
    qs[1], qs[2] = qs[0] + h, qs[0] + 2 * h
    around = [fit_at(x, start) for x in qs]
    c = [f.rss_px2 / scale for f in around]
    curv = (c[0] - 2 * c[1] + c[2]) / h**2
    q_err = math.sqrt(2.0 / curv) if curv > 0 else math.inf
    q_err = math.hypot(q_err, _misfit_band([*nodes, q], [*fits, best]))
    # the shared parameters follow q along the profile: their error gains slope * q_err
    slope = (around[2].x - around[0].x) / (qs[2] - qs[0])
    shift = slope * q_err if math.isfinite(q_err) else np.full(3, math.inf)
    return q, q_err, replace(best, sys={**best.sys, "law_parameter": shift})


def _misfit_band(qs: list[float], fits: list[OutlineFit]) -> float:
    """Half the span of the profile's points whose shape misfit is within
    :data:`LAW_MISFIT_GAIN_PX` of the best's: the parameter's values the outline cannot tell
    apart (a systematic part of its error, beside the statistical one)."""
    misfit = np.array([np.nanmax(f.misfit_px) for f in fits], dtype=float)
    misfit = np.where(np.isfinite(misfit), misfit, np.inf)
    if not (misfit[np.isfinite(misfit)] > PATTERN_FLOOR_PX).any():
        return 0.0  # white residuals: the statistical error holds
    close = [x for x, m in zip(qs, misfit, strict=True) if m <= misfit.min() + LAW_MISFIT_GAIN_PX]
    return (max(close) - min(close)) / 2.0 if close else 0.0


def source_of(law: str, law_params: Mapping[str, float]):
    """The model (solver units) of a fitted law at its parameters: the shipped neo-Hookean
    table, or the law's table sliced at its parameter (e.g. a contour fit's result)."""
    if law == "neo-hookean" or law not in LAW_GRIDS:
        return solver.load_table()
    table = law_options.law_table(law)
    return LawTableSlice(table, table.coordinate(law_params[table.parameter]))


def fit_law(
    speeds,
    law: str,
    law_params: Mapping[str, float],
    fit_kwargs: dict,
    model=None,
    start=None,
) -> LawCandidate:
    """One law's contour fit: neo-Hookean (the shipped table, or ``model``), a law's table at
    its fixed parameter, or its profile over the free one (``start``: a neo-Hookean fit of the
    same frames, or its ``x``, to start the profile from)."""
    if model is not None or law == "neo-hookean" or law not in LAW_GRIDS:
        source = solver.load_table() if model is None else model
        name = "fe-table" if model is None else str(getattr(model, "name", "model"))
        fit = fit_outlines(speeds, source=source, **fit_kwargs)
        return LawCandidate(law, source, name, {}, {}, fit, 3)
    table = law_options.law_table(law)
    fixed = law_options.fixed_law_params(law, law_params)
    name = f"fe-table-{law}"
    if fixed:
        source = LawTableSlice(table, table.coordinate(fixed[table.parameter]))
        fit = fit_outlines(speeds, source=source, **fit_kwargs)
        return LawCandidate(law, source, name, fixed, {table.parameter: math.nan}, fit, 3)
    q, q_err, fit = _profile(table, speeds, fit_kwargs, start)
    value = table.grid.to_parameter(q)
    # the parameter's error from the coordinate's (1/Jm for Gent)
    dvalue = abs(table.grid.to_parameter(q + 1e-6) - value) / 1e-6 if math.isfinite(value) else 0
    err = dvalue * q_err if math.isfinite(q_err) else math.inf
    source = LawTableSlice(table, q)
    return LawCandidate(law, source, name, {table.parameter: value}, {table.parameter: err}, fit, 4)


def choose_law(
    speeds, law_params: Mapping[str, float], fit_kwargs: dict, edge_offsets: bool | None = None
) -> tuple[LawCandidate, list[tuple[LawCandidate, float]], list[str], bool]:
    """Every law fitted; the chosen one, each with its ΔAIC, the laws that failed, and whether
    the outline tells the laws apart (:func:`shape_tells_laws`; if not, the simplest law is
    chosen and every law is as good). The edge offsets are the optics', not the law's: fitted
    or held (``edge_offsets``) alike for every law, as the neo-Hookean fit chooses when None."""
    cands, failed = [], []
    for law in LAWS:
        mine = {p.name for p in LAWS[law].parameters}
        own = {k: v for k, v in law_params.items() if k in mine}
        try:
            start = cands[0].fit if cands and cands[0].law == "neo-hookean" else None
            if cands and edge_offsets is None:
                edge_offsets = cands[0].fit.edge_offsets_fitted
            kwargs = {**fit_kwargs, "edge_offsets": edge_offsets}
            cands.append(fit_law(speeds, law, own, kwargs, start=start))
        except (FitError, FitInputError) as exc:
            failed.append(f"{law} ({exc})")
    if not cands:
        raise FitError(f"no law could be fitted to the outlines: {'; '.join(failed)}")
    best = min(cands, key=lambda c: c.fit.rss_px2)
    scale = best.fit.rss_px2 / max(best.fit.n_points, 1) * best.fit.tau
    aic = np.array([c.fit.rss_px2 / scale + 2 * c.n_aic for c in cands])
    delta = aic - aic.min()
    told = shape_tells_laws(cands)
    close = [
        c for c, d in zip(cands, delta, strict=True) if d < laws.AIC_INDISTINGUISHABLE or not told
    ]
    chosen = _simplest(close)
    return chosen, list(zip(cands, delta.tolist(), strict=True)), failed, told


def _simplest(cands):
    """The candidate with the fewest parameters (the registry's order breaks ties)."""
    return min(cands, key=lambda c: (c.n_aic, list(LAWS).index(c.law)))


def shape_tells_laws(cands) -> bool:
    """Whether the outline's shape can tell the laws apart: the best-fitting law leaves no
    shape misfit above :data:`~sdt_pipeline.fit.contour.MISFIT_WARN_PX` (the edge model
    describes the edge). Else a pattern of the edge's offset (a silhouette, pixel-locking, a
    bright rim: 0.05-0.1 px) weighs as much as the laws' differences at one speed (a
    neo-Hookean bead's outline on such optics is "better" fitted by Mooney-Rivlin with G0
    twice the truth), and the AIC does not choose. Nor does it when the best law lowers the
    simplest law's misfit by less than :data:`LAW_MISFIT_GAIN_PX` where the simplest leaves a
    residual pattern (above :data:`PATTERN_FLOOR_PX`): the edge model's own pattern is that
    large."""
    return not laws_untold_why(cands)


def laws_untold_why(cands) -> str:
    """Why the outline cannot tell the laws apart (the rule of :func:`shape_tells_laws` that
    stopped it, with its figures), or "" when it can."""
    best = min(cands, key=lambda c: c.fit.rss_px2)
    simplest = _simplest(cands)
    best_misfit = float(np.nanmax(best.fit.misfit_px))
    own = float(np.nanmax(simplest.fit.misfit_px))
    more = "; 3 or more speeds (a d series) tell the laws apart"
    if best_misfit > MISFIT_WARN_PX:
        return (
            f"the best law's ({best.law}) shape misfit {best_misfit:.2g} px exceeds"
            f" {MISFIT_WARN_PX:g} px: an edge the edge model does not describe weighs as much"
            " as the laws at one speed" + more
        )
    if own <= PATTERN_FLOOR_PX or own - best_misfit >= LAW_MISFIT_GAIN_PX:
        return ""
    return (
        f"{best.law} lowers the {simplest.law} shape misfit by {own - best_misfit:.2g} px only"
        f" ({own:.2g} -> {best_misfit:.2g} px; less than {LAW_MISFIT_GAIN_PX:g} px): the edge"
        " model's own residual pattern is that large" + more
    )
