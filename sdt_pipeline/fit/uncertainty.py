"""Uncertainties of (G0, Gamma) from a fit in (ln G0, beta).

*Statistical*: the covariance from the Jacobian of the weighted residuals, scaled by the
residual scatter without per-point errors, or by the Birge ratio sqrt(chi²/dof) when weighted
points scatter improbably far beyond their error bars (:func:`error_scale`); and the
profile-likelihood intervals, where chi² rises by ``PROFILE_DELTA_CHI2`` (times that scale)
with the other parameter re-optimised (:func:`profile_intervals`).

*Systematic* (:func:`systematic_errors`): one part per stated input error (R0, delta_rho, the
rpm scale, the pixel size, the refractive index: :mod:`sdt_pipeline.fit.systematics`), and
the shape measurement's own bias propagated through the fit's linearisation
(:func:`shape_bias_covariance`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sdt_pipeline.fit.input_errors import input_parts
from sdt_pipeline.fit.inputs import FitInputs
from sdt_pipeline.fit.problem import LeastSquaresProblem, minimize_1d, minimize_nd
from sdt_pipeline.fit.systematics import ErrorPart

__all__ = [
    "CHI2_P_VALUE_WARNING",
    "EXACT_FIT_RESIDUAL",
    "PROFILE_DELTA_CHI2",
    "ErrorScale",
    "StatisticalErrors",
    "SystematicErrors",
    "birge_ratio2",
    "error_scale",
    "law_intervals",
    "parameter_covariance",
    "profile_interval",
    "profile_intervals",
    "shape_bias_covariance",
    "statistical_errors",
    "systematic_errors",
    "total_errors",
]

#: Profile-likelihood level of a 68.3 % (1 sigma) interval for one parameter.
PROFILE_DELTA_CHI2 = 1.0
#: A chi² this improbable (either tail) means the model or the error bars are wrong.
CHI2_P_VALUE_WARNING = 0.01
#: Normalised residuals all below this are an exact fit (noise-free data).
EXACT_FIT_RESIDUAL = 1e-6
#: Profile interval ends are located to this fraction of the parameter's standard error.
_PROFILE_XTOL = 1e-4
#: Steps out of the optimum (each x1.6) before an interval end is declared unbounded.
_PROFILE_MAX_STEPS = 60
_PROFILE_STEP_GROWTH = 1.6
#: Smallest step of the Gamma profile, relative to the larger of Gamma and G0 R0.
_GAMMA_MIN_STEP_REL = 1e-6


def birge_ratio2(chi2: float, dof: int) -> float:
    """chi²/dof when chi² is improbably large (p < CHI2_P_VALUE_WARNING), else 1."""
    from scipy import special  # lazy (see solver.law_table); chdtrc: chi2.sf without scipy.stats

    if dof > 0 and float(special.chdtrc(dof, chi2)) < CHI2_P_VALUE_WARNING:
        return chi2 / dof
    return 1.0


@dataclass(frozen=True)
class ErrorScale:
    """``birge2``: the Birge ratio² applied to weighted errors (1 unless chi² is improbable);
    ``scale2``: the variance scale of the covariance (chi²/dof without per-point errors, as in
    an ordinary least-squares fit; ``birge2`` with them)."""

    birge2: float
    scale2: float


def error_scale(chi2: float, dof: int, *, weighted: bool) -> ErrorScale:
    """The scale of the statistical errors (see :class:`ErrorScale`)."""
    birge2 = birge_ratio2(chi2, dof) if weighted else 1.0
    scale2 = (chi2 / dof if dof > 0 else math.nan) if not weighted else birge2
    return ErrorScale(birge2=birge2, scale2=scale2)


def parameter_covariance(
    jacobian: np.ndarray, scale: ErrorScale, *, override: np.ndarray | None = None
) -> np.ndarray | None:
    """Covariance of (ln G0, beta): ``override`` (a method's own, from the error bars) times
    the Birge ratio², else ``inv(JᵀJ)`` times the scale; None when ``JᵀJ`` is singular."""
    if override is not None:
        return override * scale.birge2
    try:
        return np.linalg.inv(jacobian.T @ jacobian) * scale.scale2
    except np.linalg.LinAlgError:
        return None


@dataclass(frozen=True)
class StatisticalErrors:
    """1-sigma statistical errors of G0 and Gamma, their covariance and correlation."""

    G0: float
    Gamma: float
    cov_G0_Gamma: float
    correlation: float


def statistical_errors(
    cov: np.ndarray, *, G0_Pa: float, beta: float, R0_m: float
) -> StatisticalErrors:
    """Propagate the covariance of (ln G0, beta) to G0 and Gamma = beta R0 G0."""
    var_u, var_b, cov_ub = cov[0, 0], cov[1, 1], cov[0, 1]
    G0_stat = G0_Pa * math.sqrt(max(var_u, 0.0))
    Gamma_stat = R0_m * G0_Pa * math.sqrt(max(beta**2 * var_u + var_b + 2 * beta * cov_ub, 0.0))
    cov_G_Gamma = G0_Pa * R0_m * G0_Pa * (beta * var_u + cov_ub)
    corr = cov_G_Gamma / (G0_stat * Gamma_stat) if G0_stat > 0 and Gamma_stat > 0 else math.nan
    return StatisticalErrors(
        G0=G0_stat, Gamma=Gamma_stat, cov_G0_Gamma=cov_G_Gamma, correlation=corr
    )


@dataclass(frozen=True)
class SystematicErrors:
    """1-sigma systematic errors of G0 and Gamma, their covariance (each part is fully
    correlated), the shape measurement's and the refractive index's variance of beta and of
    any further fitted parameter (a law's, in ``var_rest_shape``), and the parts."""

    G0: float
    Gamma: float
    cov_G0_Gamma: float
    var_beta_shape: float
    var_rest_shape: tuple[float, ...] = ()
    parts: tuple[ErrorPart, ...] = ()


def shape_bias_covariance(
    J: np.ndarray, d: np.ndarray, sigma: np.ndarray, rel: float
) -> np.ndarray:
    """Covariance of (ln G0, beta) from a bias of the measured d of relative size ``rel``.

    Two independent patterns, each of amplitude ``rel``: a common scale (``rel * d``) and a
    ramp across the fitted d range (``rel * d * t``, t from -1 to +1). Each shifts the
    weighted least-squares optimum by ``pinv(J) @ (delta_d / sigma)`` (linearised).
    """
    if rel <= 0 or d.size < 2 or not np.all(np.isfinite(J)):
        return np.zeros((J.shape[1], J.shape[1]))
    span = d.max() - d.min()
    t = 2.0 * (d - d.min()) / span - 1.0 if span > 0 else np.zeros_like(d)
    pinv = np.linalg.pinv(J)
    shifts = [pinv @ (rel * d * pattern / sigma) for pattern in (np.ones_like(d), t)]
    return sum(np.outer(x, x) for x in shifts)


def systematic_errors(
    inputs: FitInputs,
    problem: LeastSquaresProblem,
    jacobian: np.ndarray,
    *,
    G0_Pa: float,
    Gamma_N_m: float,
    beta: float,
) -> SystematicErrors:
    """The systematic errors: each stated input error's part
    (:func:`~sdt_pipeline.fit.input_errors.input_parts`) and the shape measurement's."""
    R0, G0 = inputs.R0_m, G0_Pa
    parts, index_shift = input_parts(
        inputs, problem.d, problem.sigma, jacobian, G0_Pa=G0, beta=beta
    )
    # The shape measurement's own bias, propagated through the fit's linearisation.
    cm = shape_bias_covariance(jacobian, problem.d, problem.sigma, inputs.aspect_ratio_rel_sys)
    var_G0_shape = max(G0**2 * cm[0, 0], 0.0)
    var_Gamma_shape = max(
        (R0 * G0) ** 2 * (beta**2 * cm[0, 0] + cm[1, 1] + 2 * beta * cm[0, 1]), 0.0
    )
    rel = inputs.aspect_ratio_rel_sys
    shape = ErrorPart(
        "shape",
        rel,
        math.sqrt(var_G0_shape) / (G0 * rel) if rel > 0 else 0.0,
        math.sqrt(var_Gamma_shape) / (Gamma_N_m * rel) if rel > 0 and Gamma_N_m > 0 else 0.0,
        math.sqrt(var_G0_shape),
        math.sqrt(var_Gamma_shape),
        G0 * R0 * G0 * (beta * cm[0, 0] + cm[0, 1]),
    )
    parts = (*parts, shape)
    # the refractive index moves the law's parameters too (fully correlated with G0's part)
    index_var = np.where(np.isfinite(index_shift), index_shift, 0.0) ** 2
    return SystematicErrors(
        G0=math.sqrt(sum(p.G0_err_Pa**2 for p in parts)),
        Gamma=math.sqrt(sum(p.Gamma_err_N_m**2 for p in parts)),
        cov_G0_Gamma=sum(p.cov_G0_Gamma for p in parts),
        var_beta_shape=cm[1, 1] + float(index_var[1]),
        var_rest_shape=tuple(float(cm[i, i] + index_var[i]) for i in range(2, cm.shape[0])),
        parts=parts,
    )


def total_errors(stat: StatisticalErrors, syst: SystematicErrors) -> tuple[float, float, float]:
    """Total 1-sigma errors of G0 and Gamma (statistical and systematic in quadrature) and
    their correlation."""
    G0_err = math.hypot(stat.G0, syst.G0)
    Gamma_err = math.hypot(stat.Gamma, syst.Gamma)
    corr_tot = (
        (stat.cov_G0_Gamma + syst.cov_G0_Gamma) / (G0_err * Gamma_err)
        if G0_err > 0 and Gamma_err > 0
        else math.nan
    )
    return G0_err, Gamma_err, corr_tot


def _profile_Gamma(
    problem: LeastSquaresProblem, gamma: float, u_start: float
) -> tuple[float, float]:
    """min over u = ln G0 of chi² at fixed Gamma (beta = Gamma / (R0 e^u)); (chi2, u)."""
    (u_lo, u_hi), (_, b_hi) = problem.bounds()[:2]
    R0 = problem.R0_m
    if gamma > 0 and math.isfinite(b_hi):
        # beta <= beta_max means e^u >= Gamma / (R0 beta_max)
        u_lo = max(u_lo, math.log(gamma / (R0 * b_hi)))
    if u_lo >= u_hi:
        return math.inf, u_start

    def rj(u: float) -> tuple[np.ndarray, np.ndarray]:
        beta = gamma / (R0 * math.exp(u))
        j = problem.jacobian((u, beta))
        return problem.residuals((u, beta)), j[:, 0] - beta * j[:, 1]

    return minimize_1d(rj, u_start, u_lo, u_hi)


def _profile_Gamma_rest(
    problem: LeastSquaresProblem, gamma: float, start: tuple[float, ...]
) -> tuple[float, tuple[float, ...]]:
    """As :func:`_profile_Gamma` with further fitted parameters (a law's), re-optimised with
    u; ``start`` and the result's second part are ``(u, *rest)``."""
    box = problem.bounds()
    (u_lo, u_hi), (_, b_hi) = box[:2]
    R0 = problem.R0_m
    if gamma > 0 and math.isfinite(b_hi):
        u_lo = max(u_lo, math.log(gamma / (R0 * b_hi)))
    if u_lo >= u_hi:
        return math.inf, start

    def params(x: np.ndarray) -> tuple[float, ...]:
        return (float(x[0]), gamma / (R0 * math.exp(x[0])), *map(float, x[1:]))

    def rj(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = params(x)
        j = problem.jacobian(p)
        cols = np.column_stack([j[:, 0] - p[1] * j[:, 1], j[:, 2:]])
        return problem.residuals(p), cols

    lo = [u_lo, *(b[0] for b in box[2:])]
    hi = [u_hi, *(b[1] for b in box[2:])]
    c, x = minimize_nd(rj, start, lo, hi)
    return c, tuple(map(float, x))


def profile_interval(
    profile: Callable[[float, float], tuple[float, float]],
    x_best: float,
    inner_best: float,
    step: float,
    lo_bound: float,
    hi_bound: float,
    level: float,
) -> tuple[float, float]:
    """Where the profiled chi² crosses ``level`` on each side of ``x_best``.

    ``profile(x, inner_start) -> (chi2, inner_opt)``; the search steps out from ``step`` (the
    standard error, where a quadratic chi² would cross) by factors of 1.6, warm-starting the
    inner fit, then brackets the crossing. An end is nan when the bound is reached first
    (except a bound at 0, which is then the end: Gamma >= 0 and beta >= 0 are physical).
    """
    return (
        _interval_end(profile, x_best, inner_best, step, lo_bound, level, sign=-1.0),
        _interval_end(profile, x_best, inner_best, step, hi_bound, level, sign=1.0),
    )


def _interval_end(
    profile: Callable[[float, float], tuple[float, float]],
    x_best: float,
    inner_best: float,
    step: float,
    bound: float,
    level: float,
    *,
    sign: float,
) -> float:
    """One end of :func:`profile_interval`: step out, then bracket the crossing."""
    from scipy import optimize  # lazy: see solver.law_table

    x_in, inner = x_best, inner_best
    h = step
    x_out = math.nan
    for _ in range(_PROFILE_MAX_STEPS):
        x_try = x_best + sign * h
        if (sign < 0 and x_try <= bound) or (sign > 0 and x_try >= bound):
            x_try = bound
        c, inner_try = profile(x_try, inner)
        if not math.isfinite(c) or c >= level:
            x_out = x_try
            break
        if x_try == bound:
            break
        x_in, inner = x_try, inner_try
        h *= _PROFILE_STEP_GROWTH
    if math.isnan(x_out):
        return bound if bound == 0.0 else math.nan
    inner_ref = [inner]

    def f(x: float) -> float:
        c, inner_ref[0] = profile(x, inner_ref[0])
        return (c if math.isfinite(c) else 1e300) - level

    try:
        return optimize.brentq(
            f, min(x_in, x_out), max(x_in, x_out), xtol=_PROFILE_XTOL * step, rtol=1e-12
        )
    except ValueError:  # the warm-started inner fits disagree at round-off level
        return x_out


def _profile_level(chi2: float, scale: ErrorScale, *, weighted: bool, n_used: int) -> float:
    """The chi² level of the intervals; -inf for an exact fit without error bars."""
    scale2 = scale.scale2
    level = chi2 + PROFILE_DELTA_CHI2 * (scale2 if math.isfinite(scale2) else math.nan)
    exact = not weighted and math.sqrt(chi2 / max(n_used, 1)) < EXACT_FIT_RESIDUAL
    if exact or (math.isfinite(level) and level <= chi2):
        return -math.inf
    return level


def profile_intervals(
    problem: LeastSquaresProblem,
    *,
    u: float,
    beta: float,
    chi2: float,
    scale: ErrorScale,
    var_u: float,
    Gamma_stat: float,
    weighted: bool,
    n_used: int,
    rest: tuple[float, ...] = (),
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Statistical profile-likelihood intervals of G0 and Gamma (Pa, N/m).

    ``rest``: the optimum of further fitted parameters (a law's), re-optimised in each
    profile. An exact fit without error bars has zero-width intervals; nan ends where the
    likelihood does not rise enough before the model's range ends.
    """
    R0 = problem.R0_m
    G0 = math.exp(u)
    Gamma = beta * R0 * G0
    level = _profile_level(chi2, scale, weighted=weighted, n_used=n_used)
    if level == -math.inf:  # exact fit without error bars
        return (G0, G0), (Gamma, Gamma)
    if not (math.isfinite(level) and math.isfinite(var_u) and var_u > 0):
        return (math.nan, math.nan), (math.nan, math.nan)
    (u_lo, u_hi), (_, b_hi) = problem.bounds()[:2]
    su = math.sqrt(var_u)
    if rest:

        def profile_u(value: float, inner: tuple[float, ...]) -> tuple[float, tuple]:
            c, p = problem.profile(0, value, (value, *inner))
            return c, p[1:]

        ulo, uhi = profile_interval(profile_u, u, (beta, *rest), su, u_lo, u_hi, level)
    else:
        ulo, uhi = profile_interval(problem.profile_first, u, beta, su, u_lo, u_hi, level)
    G0_int = (
        math.exp(ulo) if math.isfinite(ulo) else math.nan,
        math.exp(uhi) if math.isfinite(uhi) else math.nan,
    )
    s_gam = max(Gamma_stat, _GAMMA_MIN_STEP_REL * max(Gamma, G0 * R0))
    gam_hi_bound = b_hi * R0 * math.exp(u_hi) if math.isfinite(b_hi) else math.inf

    if rest:

        def profile_Gamma_rest(gamma: float, start: tuple[float, ...]) -> tuple[float, tuple]:
            return _profile_Gamma_rest(problem, gamma, start)

        Gamma_int = profile_interval(
            profile_Gamma_rest, Gamma, (u, *rest), s_gam, 0.0, gam_hi_bound, level
        )
        return G0_int, Gamma_int

    def profile_Gamma(gamma: float, u_start: float) -> tuple[float, float]:
        return _profile_Gamma(problem, gamma, u_start)

    Gamma_int = profile_interval(profile_Gamma, Gamma, u, s_gam, 0.0, gam_hi_bound, level)
    return G0_int, Gamma_int


def law_intervals(
    problem: LeastSquaresProblem,
    params: tuple[float, ...],
    *,
    cov: np.ndarray,
    chi2: float,
    scale: ErrorScale,
    weighted: bool,
    n_used: int,
) -> tuple[tuple[float, float], ...]:
    """Profile-likelihood intervals of the fitted parameters after ``(ln G0, beta)`` (a law's,
    in the model's coordinates), the others re-optimised; an end on a bound at 0 is 0 (the
    neo-Hookean limit), nan where the table ends first."""
    level = _profile_level(chi2, scale, weighted=weighted, n_used=n_used)
    box = problem.bounds()
    out = []
    for i in range(2, len(params)):
        x = params[i]
        var = cov[i, i]
        if level == -math.inf:
            out.append((x, x))
            continue
        if not (math.isfinite(level) and math.isfinite(var) and var > 0):
            out.append((math.nan, math.nan))
            continue

        def profile_i(value: float, inner: tuple[float, ...], i: int = i) -> tuple[float, tuple]:
            return problem.profile(i, value, inner)

        lo, hi = box[i]
        out.append(profile_interval(profile_i, x, params, math.sqrt(var), lo, hi, level))
    return tuple(out)
