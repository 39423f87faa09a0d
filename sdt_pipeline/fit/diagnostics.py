"""Plain-words warnings about a fit: how well Gamma is constrained, how many points, chi², a
trend in the residuals, a neo-Hookean law the data reject, parameters at a bound, points beyond
the model's range.

:func:`diagnose` runs every check in a fixed order; each check is a function of the fit's
numbers returning its warnings.

Every warning of the fit package is a :class:`~sdt_pipeline.findings.Finding` made where it
arises, its severity set there: ``"warning"`` when G0, Γ or their errors cannot be taken at
face value (errors scaled by the Birge ratio, a law that does not describe the data, a fit at
the edge of the model's range, a trend in the residuals, equal weights, Γ poorly constrained,
G0 or Γ not determined, a chosen law's bend that a wrong refractive index explains as well,
the DOLFINx check disagreeing or failing...), ``"info"`` when the numbers stand as quoted (few
points, so that the checks say little; error bars larger than the scatter, so that the errors
are conservative; which law a comparison chose). :data:`FIT_FINDING_KINDS` lists the kinds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.uncertainty import CHI2_P_VALUE_WARNING, EXACT_FIT_RESIDUAL

__all__ = [
    "FEW_POINTS",
    "FIT_FINDING_KINDS",
    "GAMMA_CONSTRAINED_MIN_ASPECT_RATIO",
    "GAMMA_POORLY_CONSTRAINED_REL_ERR",
    "LAW_INADEQUATE_P_VALUE",
    "LAW_MISFIT_REDUCED_CHI2",
    "RUNS_P_VALUE_WARNING",
    "RUNS_TEST_MIN_POINTS",
    "SEVERITIES",
    "SINGLE_POINT_CHI2_FRACTION",
    "FitFigures",
    "diagnose",
    "law_words",
    "one_point_dominates",
    "runs_test_p",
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
#: A fit whose chi² is this improbable *and* whose residuals trend with omega, or whose
#: chi²/dof exceeds :data:`LAW_MISFIT_REDUCED_CHI2`, is clearly inadequate, whatever its law:
#: the warning suggests comparing the laws (``law="auto"``).
LAW_INADEQUATE_P_VALUE = 1e-3
#: A chi²/dof this large is a misfit of the law even without a visible trend (with few points
#: the runs test cannot show one): error bars ten times too small are not a measurement's.
LAW_MISFIT_REDUCED_CHI2 = 10.0
#: One point carrying more than this fraction of chi² is a bad point (its rpm, its shape), not
#: a wrong law, which bends every residual: no law is suggested (the pipeline names the speed),
#: unless the others, fitted without it, are still far from the curve (``chi2_without_worst``:
#: a wrong law's misfit often peaks at the fastest speed once every point has its real error).
SINGLE_POINT_CHI2_FRACTION = 0.6
#: The trend: too few sign runs (the runs test), or a smooth curve in omega, a quadratic
#: explaining the normalised residuals' scatter with an F-test p-value below this (the
#: signature of a wrong law: a bend across the speeds, which the runs test misses with few
#: points).
TREND_P_VALUE = 0.01
#: How each law is named in the chi² warning (the bead "is not neo-Hookean").
_LAW_WORDS = {"neo-hookean": "neo-Hookean", "mooney-rivlin": "Mooney-Rivlin", "gent": "Gent"}
#: Severities of a fit's finding: "warning" changes what a number is worth, "info" does not.
SEVERITIES = ("warning", "info")


@dataclass(frozen=True, eq=False)
class FitFigures:
    """The numbers of a finished fit that the checks look at.

    ``d``: all measured d; ``used``: the points in the fit; ``norm``: normalised residuals;
    ``alpha_max_fit``: alpha of the fastest used point; ``beta_max``, ``alpha_max_model``: the
    model's range (at the fitted beta); ``Gamma_int``: Gamma's profile interval;
    ``chi2``, ``norm``: against the errors the points really have (their bars and the
    per-point floor); ``chi2_scatter``: against their error bars alone (None: as ``chi2``),
    which says whether the bars are too large (the floor bounds a bias that may be smaller
    for this bead).
    ``chi2_without_worst``, ``dof_without_worst``: chi² (judged as ``chi2``) and dof of the
    others refitted without the point of largest residual, when one point dominates chi²
    (:func:`one_point_dominates`; None: not computed).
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
    chi2_scatter: float | None = None
    chi2_without_worst: float | None = None
    dof_without_worst: int = 0


def one_point_dominates(r: np.ndarray) -> bool:
    """Whether one of the normalised residuals ``r`` carries more than
    :data:`SINGLE_POINT_CHI2_FRACTION` of their chi²."""
    return bool(np.all(np.isfinite(r)) and np.max(r**2) > SINGLE_POINT_CHI2_FRACTION * np.sum(r**2))


def _one_bad_point(fit: FitFigures, r: np.ndarray) -> bool:
    """One point dominates chi² and the others, refitted without it, are described (or cannot
    be judged): a bad point, not a wrong law."""
    from scipy import special  # lazy (see solver.law_table)

    if not one_point_dominates(r):
        return False
    if fit.chi2_without_worst is None or fit.dof_without_worst <= 0:
        return True
    p = float(special.chdtrc(fit.dof_without_worst, fit.chi2_without_worst))  # chi2.sf
    return not p < LAW_INADEQUATE_P_VALUE


def law_words(law: str) -> str:
    """A law's name in a sentence (``"neo-Hookean"``, ``"Mooney-Rivlin"``, ``"Gent"``)."""
    return _LAW_WORDS.get(law, law)


def diagnose(fit: FitFigures) -> list[Finding]:
    """All findings about ``fit``, in a fixed order."""
    return [
        *_gamma_constraint(fit),
        *_few_points(fit),
        *_chi2_tails(fit),
        *_residual_trend(fit),
        *_law_inadequate(fit),
        *_beta_at_bound(fit),
        *_beyond_model_range(fit),
    ]


def _gamma_constraint(fit: FitFigures) -> list[Finding]:
    d_top = fit.d.max()
    if d_top < GAMMA_CONSTRAINED_MIN_ASPECT_RATIO:
        message = (
            f"no point reaches d >= {GAMMA_CONSTRAINED_MIN_ASPECT_RATIO:g} (largest d ="
            f" {d_top:.3g}): in small deformations d depends mainly on alpha/(7.6 + 8 beta),"
            " so Gamma is poorly constrained; spin faster to separate G0 and Gamma"
        )
        short = "Γ poorly constrained (no speed reaches d = 2)"
        return [Finding("small_deformation", "warning", message, (), short)]
    open_interval = not math.isfinite(fit.Gamma_int[1])
    if fit.beta > 0 and (
        fit.Gamma_err > GAMMA_POORLY_CONSTRAINED_REL_ERR * fit.Gamma or open_interval
    ):
        message = (
            "Gamma is poorly constrained (its interval is open)"
            if open_interval
            else f"Gamma is poorly constrained (relative error {fit.Gamma_err / fit.Gamma:.0%})"
        )
        return [Finding("gamma_poor", "warning", message, (), "Γ poorly constrained")]
    return []


def _few_points(fit: FitFigures) -> list[Finding]:
    n_used = int(fit.used.sum())
    if n_used >= FEW_POINTS:
        return []
    message = (
        f"only {n_used} points enter the fit of {n_used - fit.dof} parameters ({fit.dof}"
        " degree(s) of freedom): chi² and the residual checks say little; measure more"
        " rotation rates"
    )
    return [Finding("few_points", "info", message, (), "few speeds")]


def _chi2_tails(fit: FitFigures) -> list[Finding]:
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    if not (fit.weighted and fit.dof > 0):
        return []
    out = []
    chi2, dof = fit.chi2, fit.dof
    p = float(special.chdtrc(dof, chi2))  # chi2.sf
    if p < CHI2_P_VALUE_WARNING:
        scale = math.sqrt(chi2 / dof)
        message = (
            f"chi²/dof = {chi2 / dof:.3g} (p = {p:.2g}): the model does not describe the"
            " points within their error bars (the errors are underestimated, or a point is"
            f" bad, or the bead is not {law_words(fit.law)}); the statistical"
            f" errors were therefore scaled up by sqrt(chi²/dof) = {scale:.3g}"
        )
        short = f"chi²/dof = {chi2 / dof:.3g} (errors ×{scale:.2g})"
        out.append(Finding("chi2_large", "warning", message, (), short))
    chi2 = chi2 if fit.chi2_scatter is None else fit.chi2_scatter
    p_low = float(special.chdtr(dof, chi2))  # chi2.cdf
    if p_low < CHI2_P_VALUE_WARNING:
        message = (
            f"chi²/dof = {chi2 / dof:.3g} is improbably small (p = {p_low:.2g}): the points"
            " scatter far less than their error bars say, so those are probably"
            " overestimated and the quoted statistical errors are too large"
        )
        out.append(Finding("chi2_small", "info", message, (), "error bars larger than the scatter"))
    return out


def _runs_trend_p(fit: FitFigures) -> float:
    """The runs test's p-value of the used normalised residuals (nan when it cannot tell)."""
    r = fit.norm[fit.used]
    if not (r.size >= RUNS_TEST_MIN_POINTS and np.all(np.isfinite(r))):
        return math.nan
    return runs_test_p(r)


def _residual_trend(fit: FitFigures) -> list[Finding]:
    r = fit.norm[fit.used]
    p_runs = _runs_trend_p(fit)
    if not (p_runs < RUNS_P_VALUE_WARNING and np.max(np.abs(r)) > EXACT_FIT_RESIDUAL):
        return []
    message = (
        f"the residuals have a trend with omega (runs test p = {p_runs:.2g}): the"
        " model's curve does not follow the shape of the data"
    )
    return [Finding("residual_trend", "warning", message, (), "the residuals trend with ω")]


def _law_inadequate(fit: FitFigures) -> list[Finding]:
    """Whatever the law, chi² far too large *and* a residual trend or a chi²/dof beyond
    :data:`LAW_MISFIT_REDUCED_CHI2`: another law? (``--law auto``)."""
    from scipy import special  # lazy (see solver.law_table); scipy.stats: slower still

    if not (fit.suggest_law_auto and fit.weighted and fit.dof > 0):
        return []
    if not float(special.chdtrc(fit.dof, fit.chi2)) < LAW_INADEQUATE_P_VALUE:  # chi2.sf
        return []
    r = fit.norm[fit.used]
    finite = bool(np.all(np.isfinite(r)))
    if _one_bad_point(fit, r):
        return []
    bend = (
        finite
        and r.size >= RUNS_TEST_MIN_POINTS
        and fit.omega is not None
        and quadratic_trend_p(fit.omega[fit.used], r) < TREND_P_VALUE
    )
    trend = _runs_trend_p(fit) < RUNS_P_VALUE_WARNING or bend
    if not (trend or fit.chi2 / fit.dof > LAW_MISFIT_REDUCED_CHI2):
        return []
    why = (
        "chi² far too large, and the residuals trend with omega"
        if trend
        else (f"chi²/dof = {fit.chi2 / fit.dof:.3g}, far too large")
    )
    name = law_words(fit.law)
    message = (
        f"the {name} law does not describe these data ({why}): the bead may stiffen or soften"
        " with strain, and G0 and Gamma are then biased; compare the elastic laws with"
        ' law="auto" (--law auto)'
    )
    short = f"not {name}: compare the laws (--law auto)"
    return [Finding("law_inadequate", "warning", message, ("model.law",), short)]


def _beta_at_bound(fit: FitFigures) -> list[Finding]:
    if fit.beta <= 0.0:
        message = (
            "the fit is at the bound Gamma = 0: the data prefer no interfacial energy; the"
            " quoted Gamma error (from the Jacobian) is not reliable, use the interval"
        )
        return [Finding("gamma_zero", "warning", message, (), "fit at the bound Γ = 0")]
    if math.isfinite(fit.beta_max) and fit.beta >= fit.beta_max * (1 - _AT_EDGE_REL):
        message = (
            f"the fit is at the largest beta of the model ({fit.beta_max:g}): Gamma is only a"
            " lower estimate; the model table does not reach this bead's beta"
        )
        short = f"fit at the largest β of the model ({fit.beta:.3g}): Γ a lower estimate"
        return [Finding("beta_max", "warning", message, (), short)]
    return []


def _beyond_model_range(fit: FitFigures) -> list[Finding]:
    if not fit.alpha_max_fit > fit.alpha_max_model * (1 - _AT_EDGE_REL):  # nan: no warning
        return []
    message = (
        f"the fastest point's alpha ({fit.alpha_max_fit:.4g}) is beyond the model's range"
        f" (alpha <= {fit.alpha_max_model:.4g} at this beta): the fit extrapolates the table"
        " and its G0 is not trustworthy"
    )
    return [Finding("alpha_beyond", "warning", message, (), "beyond the model's range")]


#: Every kind of finding the fit package makes, with its severity (a test checks each is made
#: in the fit's sources; the severity is set where the finding is made).
FIT_FINDING_KINDS: dict[str, str] = {
    "equal_weights": "warning",
    "beyond_table": "warning",
    "fe_check_failed": "warning",
    "fe_check_differs": "warning",
    "degenerate": "warning",
    "small_deformation": "warning",
    "gamma_poor": "warning",
    "few_points": "info",
    "law_inadequate": "warning",
    "law_misfit": "warning",
    "laws_indistinguishable": "info",
    "law_chosen": "info",
    "law_or_index": "warning",  # fit/laws.py: the chosen law's bend also a wrong index's
    "chi2_large": "warning",
    "chi2_small": "info",
    "residual_trend": "warning",
    "gamma_zero": "warning",
    "beta_max": "warning",
    "alpha_beyond": "warning",
    "paper_bias": "warning",
    "undetermined": "warning",  # fit/determined.py: a total error beyond half the value
    # a liquid drop's Γ (sdt_pipeline.drop.fit; its checks' warnings are "check:<name>")
    "gamma_scatter": "warning",
    "one_speed": "warning",
    # the contour method (sdt_pipeline.fit.contour_method, contour_checks)
    "contour_misfit": "warning",
    "contour_gamma_loose": "warning",
    "contour_speeds_disagree": "warning",
    "windows_trend": "warning",  # fit/contour_windows.py: a changing shape (G0(t))
    "fe_check_contour": "warning",
}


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
