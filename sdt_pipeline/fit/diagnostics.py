"""Plain-words warnings about a fit: how well Gamma is constrained, how many points, chi², a
trend in the residuals, a neo-Hookean law the data reject, parameters at a bound, points beyond
the model's range.

:func:`diagnose` runs every check in a fixed order; each check is a function of the fit's
numbers returning its warnings.

What each warning of the fit package means for the numbers is written once, here
(:data:`FIT_WARNING_KINDS`, :func:`classify_fit_warning`): severity ``"warning"`` when G0, Γ
or their errors cannot be taken at face value (errors scaled by the Birge ratio, a fit at the
edge of the model's range, a trend in the residuals, equal weights, Γ poorly constrained, the
DOLFINx check disagreeing or failing...), ``"info"`` when the numbers stand as quoted (few
points, so that the checks say little; error bars larger than the scatter, so that the errors
are conservative). A warning no kind recognises counts as ``"warning"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sdt_pipeline.fit.uncertainty import CHI2_P_VALUE_WARNING, EXACT_FIT_RESIDUAL

if TYPE_CHECKING:
    from sdt_pipeline.fit.result import FitResult

__all__ = [
    "FEW_POINTS",
    "FIT_WARNING_KINDS",
    "GAMMA_CONSTRAINED_MIN_ASPECT_RATIO",
    "GAMMA_POORLY_CONSTRAINED_REL_ERR",
    "LAW_INADEQUATE_P_VALUE",
    "RUNS_P_VALUE_WARNING",
    "RUNS_TEST_MIN_POINTS",
    "SEVERITIES",
    "FitFigures",
    "FitWarningKind",
    "classify_fit_warning",
    "diagnose",
    "runs_test_p",
    "short_fit_warning",
]

#: Below this largest d the curve is still close to its small-deformation limit
#: d - 1 ~ alpha / (38/5 + 8 beta) (exact incompressible sphere; the paper's biaxial estimate
#: has 10 for 38/5), where G0 and Gamma enter only through one combination.
GAMMA_CONSTRAINED_MIN_ASPECT_RATIO = 2.0
#: With fewer points than this, chi²/dof and the residual-trend test say little.
FEW_POINTS = 5
#: Runs test on the signs of the residuals ordered by omega: this few runs means a trend.
RUNS_P_VALUE_WARNING = 0.05
#: The runs test needs this many points to ever reach the level above.
RUNS_TEST_MIN_POINTS = 6
#: A relative error of Gamma above this is reported as "poorly constrained": the value then
#: gives little more than an order of magnitude.
GAMMA_POORLY_CONSTRAINED_REL_ERR = 0.5
#: Relative margin within which a value is at its bound (against round-off).
_AT_EDGE_REL = 1e-9
#: A neo-Hookean fit whose chi² is this improbable *and* whose residuals trend with omega is
#: clearly inadequate: the warning suggests comparing the laws (``law="auto"``).
LAW_INADEQUATE_P_VALUE = 1e-3
#: The trend: too few sign runs (the runs test), or a smooth curve in omega, a quadratic
#: explaining the normalised residuals' scatter with an F-test p-value below this (the
#: signature of a wrong law: a bend across the speeds, which the runs test misses with few
#: points).
TREND_P_VALUE = 0.01
#: How each law is named in the chi² warning (the bead "is not neo-Hookean").
_LAW_WORDS = {"neo-hookean": "neo-Hookean", "mooney-rivlin": "Mooney-Rivlin", "gent": "Gent"}
#: Severities of a warning: "warning" changes what a number is worth, "info" does not.
SEVERITIES = ("warning", "info")


@dataclass(frozen=True, eq=False)
class FitFigures:
    """The numbers of a finished fit that the checks look at.

    ``d``: all measured d; ``used``: the points in the fit; ``norm``: normalised residuals;
    ``alpha_max_fit``: alpha of the fastest used point; ``beta_max``, ``alpha_max_model``: the
    model's range (at the fitted beta); ``Gamma_int``: Gamma's profile interval.
    """

    d: np.ndarray
    used: np.ndarray
    norm: np.ndarray
    chi2: float
    dof: int
    weighted: bool
    beta: float
    beta_max: float
    alpha_max_fit: float
    alpha_max_model: float
    Gamma: float
    Gamma_err: float
    Gamma_int: tuple[float, float]
    law: str = "neo-hookean"
    suggest_law_auto: bool = True
    omega: np.ndarray | None = None


def diagnose(fit: FitFigures) -> list[str]:
    """All warnings about ``fit``, in a fixed order."""
    return [
        *_gamma_constraint(fit),
        *_few_points(fit),
        *_chi2_tails(fit),
        *_residual_trend(fit),
        *_law_inadequate(fit),
        *_beta_at_bound(fit),
        *_beyond_model_range(fit),
    ]


def _gamma_constraint(fit: FitFigures) -> list[str]:
    d_top = fit.d.max()
    if d_top < GAMMA_CONSTRAINED_MIN_ASPECT_RATIO:
        return [
            f"no point reaches d >= {GAMMA_CONSTRAINED_MIN_ASPECT_RATIO:g} (largest d ="
            f" {d_top:.3g}): in small deformations d depends mainly on alpha/(7.6 + 8 beta),"
            " so Gamma is poorly constrained; spin faster to separate G0 and Gamma"
        ]
    open_interval = not math.isfinite(fit.Gamma_int[1])
    if fit.beta > 0 and (
        fit.Gamma_err > GAMMA_POORLY_CONSTRAINED_REL_ERR * fit.Gamma or open_interval
    ):
        return [
            "Gamma is poorly constrained (its interval is open)"
            if open_interval
            else f"Gamma is poorly constrained (relative error {fit.Gamma_err / fit.Gamma:.0%})"
        ]
    return []


def _few_points(fit: FitFigures) -> list[str]:
    n_used = int(fit.used.sum())
    if n_used >= FEW_POINTS:
        return []
    return [
        f"only {n_used} points enter the fit of {n_used - fit.dof} parameters ({fit.dof}"
        " degree(s) of freedom): chi² and the residual checks say little; measure more"
        " rotation rates"
    ]


def _chi2_tails(fit: FitFigures) -> list[str]:
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    if not (fit.weighted and fit.dof > 0):
        return []
    out = []
    chi2, dof = fit.chi2, fit.dof
    p = float(special.chdtrc(dof, chi2))  # chi2.sf
    if p < CHI2_P_VALUE_WARNING:
        out.append(
            f"chi²/dof = {chi2 / dof:.3g} (p = {p:.2g}): the model does not describe the"
            " points within their error bars (the errors are underestimated, or a point is"
            f" bad, or the bead is not {_LAW_WORDS.get(fit.law, fit.law)}); the statistical"
            f" errors were therefore scaled up by sqrt(chi²/dof) = {math.sqrt(chi2 / dof):.3g}"
        )
    p_low = float(special.chdtr(dof, chi2))  # chi2.cdf
    if p_low < CHI2_P_VALUE_WARNING:
        out.append(
            f"chi²/dof = {chi2 / dof:.3g} is improbably small (p = {p_low:.2g}): the points"
            " scatter far less than their error bars say, so those are probably"
            " overestimated and the quoted statistical errors are too large"
        )
    return out


def _residual_trend(fit: FitFigures) -> list[str]:
    r = fit.norm[fit.used]
    if not (
        r.size >= RUNS_TEST_MIN_POINTS
        and np.all(np.isfinite(r))
        and np.max(np.abs(r)) > EXACT_FIT_RESIDUAL
    ):
        return []
    p_runs = runs_test_p(r)
    if not p_runs < RUNS_P_VALUE_WARNING:
        return []
    return [
        f"the residuals have a trend with omega (runs test p = {p_runs:.2g}): the"
        " model's curve does not follow the shape of the data"
    ]


def _law_inadequate(fit: FitFigures) -> list[str]:
    """A neo-Hookean fit with chi² far too large *and* a residual trend: another law?"""
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    if not (fit.law == "neo-hookean" and fit.suggest_law_auto and fit.weighted and fit.dof > 0):
        return []
    if not float(special.chdtrc(fit.dof, fit.chi2)) < LAW_INADEQUATE_P_VALUE:  # chi2.sf
        return []
    r = fit.norm[fit.used]
    if not (r.size >= RUNS_TEST_MIN_POINTS and np.all(np.isfinite(r))):
        return []
    bend = fit.omega is not None and quadratic_trend_p(fit.omega[fit.used], r) < TREND_P_VALUE
    if not (runs_test_p(r) < RUNS_P_VALUE_WARNING or bend):
        return []
    return [
        "the neo-Hookean law does not describe these data (chi² far too large, and the"
        " residuals trend with omega): the bead may stiffen or soften with strain, and G0 and"
        ' Gamma are then biased; compare the elastic laws with law="auto" (--law auto)'
    ]


def _beta_at_bound(fit: FitFigures) -> list[str]:
    if fit.beta <= 0.0:
        return [
            "the fit is at the bound Gamma = 0: the data prefer no interfacial energy; the"
            " quoted Gamma error (from the Jacobian) is not reliable, use the interval"
        ]
    if math.isfinite(fit.beta_max) and fit.beta >= fit.beta_max * (1 - _AT_EDGE_REL):
        return [
            f"the fit is at the largest beta of the model ({fit.beta_max:g}): Gamma is only a"
            " lower estimate; the model table does not reach this bead's beta"
        ]
    return []


def _beyond_model_range(fit: FitFigures) -> list[str]:
    if not fit.alpha_max_fit > fit.alpha_max_model * (1 - _AT_EDGE_REL):  # nan: no warning
        return []
    return [
        f"the fastest point's alpha ({fit.alpha_max_fit:.4g}) is beyond the model's range"
        f" (alpha <= {fit.alpha_max_model:.4g} at this beta): the fit extrapolates the table"
        " and its G0 is not trustworthy"
    ]


@dataclass(frozen=True)
class FitWarningKind:
    """One kind of fit warning: how to recognise it and what it means for the numbers.

    Attributes
    ----------
    name : str
        Short identifier.
    marker : str
        A fixed part of the warning's text (a test checks that each is in the fit's sources).
    severity : {"warning", "info"}
        See the module docstring.
    short : str
        The warning in a few words for a terminal line; ``{r.<attribute>}`` fields are filled
        from the :class:`~sdt_pipeline.fit.FitResult`.
    """

    name: str
    marker: str
    severity: str
    short: str


#: Every warning the fit package gives, first match wins (see the module docstring).
FIT_WARNING_KINDS: tuple[FitWarningKind, ...] = (
    FitWarningKind(
        "equal_weights",
        "all points were fitted with equal weights",
        "warning",
        "equal weights (error bars missing for some speeds)",
    ),
    FitWarningKind(
        "beyond_table", "is beyond the model table's range", "warning", "d beyond the model table"
    ),
    FitWarningKind(
        "fe_check_failed",
        "the direct FE check at the optimum did not converge",
        "warning",
        "the DOLFINx check at the optimum did not converge",
    ),
    FitWarningKind(
        "fe_check_differs",
        "the model table differs from the direct FE solution",
        "warning",
        "the DOLFINx check disagrees with the model table",
    ),
    FitWarningKind(
        "degenerate", "the fit is degenerate", "warning", "G0 and Γ cannot be separated"
    ),
    FitWarningKind(
        "small_deformation",
        "no point reaches d >=",
        "warning",
        "Γ poorly constrained (no speed reaches d = 2)",
    ),
    FitWarningKind(
        "gamma_poor", "Gamma is poorly constrained (", "warning", "Γ poorly constrained"
    ),
    FitWarningKind("few_points", "points enter the fit of", "info", "few speeds"),
    FitWarningKind(
        "law_inadequate",
        "the neo-Hookean law does not describe these data",
        "warning",
        "not neo-Hookean: compare the laws (--law auto)",
    ),
    FitWarningKind(
        "laws_indistinguishable",
        "the data cannot tell the elastic laws apart",
        "info",
        "the laws are indistinguishable (model spread in the errors)",
    ),
    FitWarningKind("law_chosen", "law comparison (AIC):", "info", "law chosen by AIC"),
    FitWarningKind(
        "chi2_large",
        "scaled up by sqrt(chi²/dof)",
        "warning",
        "chi²/dof = {r.reduced_chi2:.3g} (errors ×{r.stat_error_scale:.2g})",
    ),
    FitWarningKind(
        "chi2_small", "is improbably small", "info", "error bars larger than the scatter"
    ),
    FitWarningKind(
        "residual_trend",
        "the residuals have a trend with omega",
        "warning",
        "the residuals trend with ω",
    ),
    FitWarningKind(
        "gamma_zero", "the fit is at the bound Gamma = 0", "warning", "fit at the bound Γ = 0"
    ),
    FitWarningKind(
        "beta_max",
        "the fit is at the largest beta of the model",
        "warning",
        "fit at the largest β of the model ({r.beta:.3g}): Γ a lower estimate",
    ),
    FitWarningKind(
        "alpha_beyond", "is beyond the model's range", "warning", "beyond the model's range"
    ),
    FitWarningKind(
        "paper_bias",
        "the straight line is only an approximation",
        "warning",
        "paper method biased by {r.paper_bias_G0_rel:+.1%} in G0",
    ),
)
#: A warning no kind recognises: worth-changing, shown as its first clause.
_UNKNOWN = FitWarningKind("other", "", "warning", "")


def classify_fit_warning(text: str) -> FitWarningKind:
    """The kind of a warning of :attr:`FitResult.warnings` (unknown: severity "warning")."""
    return next((k for k in FIT_WARNING_KINDS if k.marker in text), _UNKNOWN)


def short_fit_warning(text: str, result: FitResult) -> str:
    """A fit warning in a few words (its kind's ``short``, filled from ``result``)."""
    kind = classify_fit_warning(text)
    if not kind.short:
        return text.split(":")[0].split(";")[0].strip()
    return kind.short.format(r=result)


def quadratic_trend_p(x: np.ndarray, r: np.ndarray) -> float:
    """F-test p-value of a quadratic in ``x`` explaining the scatter of ``r`` about its mean
    (small: the residuals follow a smooth curve rather than scatter)."""
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    n = r.size
    if n < 4:
        return 1.0
    u = (x - x.mean()) / (x.std() or 1.0)
    design = np.column_stack([np.ones(n), u, u**2])
    coef, *_ = np.linalg.lstsq(design, r, rcond=None)
    ss_res = float(np.sum((r - design @ coef) ** 2))
    ss_tot = float(np.sum((r - r.mean()) ** 2))
    if ss_tot <= 0.0:
        return 1.0
    if ss_res <= 0.0:
        return 0.0
    f = ((ss_tot - ss_res) / 2.0) / (ss_res / (n - 3))
    return float(special.fdtrc(2, n - 3, f))  # f.sf


def runs_test_p(r: np.ndarray) -> float:
    """One-sided Wald–Wolfowitz p-value for too few sign runs in ``r`` (exact for small n)."""
    s = r > 0
    n1 = int(s.sum())
    n2 = int(s.size - n1)
    if n1 == 0 or n2 == 0:
        return 0.0 if s.size >= RUNS_TEST_MIN_POINTS else 1.0
    runs = 1 + int(np.count_nonzero(s[1:] != s[:-1]))
    # Exact distribution of the number of runs given n1, n2.
    total = math.comb(n1 + n2, n1)
    p = 0.0
    for k in range(2, runs + 1):
        if k % 2 == 0:
            m = k // 2
            ways = 2 * math.comb(n1 - 1, m - 1) * math.comb(n2 - 1, m - 1)
        else:
            m = (k - 1) // 2
            ways = math.comb(n1 - 1, m) * math.comb(n2 - 1, m - 1) + math.comb(
                n1 - 1, m - 1
            ) * math.comb(n2 - 1, m)
        p += ways / total
    return p
