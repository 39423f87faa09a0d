"""From a method's optimum to a :class:`FitResult`: the steps every method shares.

A method finds ``(ln G0, beta)`` (and the coordinates of a law's fitted parameters) and hands
an :class:`Optimum` to :func:`assemble_result`, which computes, in this order: chi² and the
error scale, the covariance, the statistical and systematic errors, the profile-likelihood
intervals, the law's parameters with their errors and intervals, the residuals of all points,
the diagnostics; then builds the result.

The optimum weighs the points by their error bars (their scatter); chi², the Birge ratio, the
normalised residuals and the checks judge the residuals against the errors the points really
have, the bars and the shape measurement's per-point floor in quadrature
(:func:`~sdt_pipeline.fit.inputs.point_sigma`), so that very precise data are not read as a
misfit of the law; the profile intervals follow the weighted problem's own chi².
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.diagnostics import FitFigures, diagnose, one_point_dominates
from sdt_pipeline.fit.inputs import FitInputs, MeasuredSeries, point_sigma
from sdt_pipeline.fit.models import ElasticModel, LawSpec
from sdt_pipeline.fit.problem import LeastSquaresProblem
from sdt_pipeline.fit.result import FitResult, LawParameters
from sdt_pipeline.fit.uncertainty import (
    ErrorScale,
    StatisticalErrors,
    SystematicErrors,
    error_scale,
    law_intervals,
    parameter_covariance,
    profile_intervals,
    statistical_errors,
    systematic_errors,
    total_errors,
)

__all__ = ["Optimum", "assemble_result"]

#: The warning when the Jacobian is singular.
_DEGENERATE = Finding(
    "degenerate",
    "warning",
    "the fit is degenerate (G0 and Gamma cannot be separated by these points)",
    (),
    "G0 and Γ cannot be separated",
)


@dataclass(frozen=True, eq=False)
class Optimum:
    """What a method found, handed to :func:`assemble_result`.

    Attributes
    ----------
    method, coefficients : str
        The method's name and the model or coefficients it used (reported).
    problem : LeastSquaresProblem
        The used points against the model whose Jacobian and profiles give the errors.
    model : ElasticModel
        The model at the optimum in ``(ln G0, beta)`` (its range enters the diagnostics).
    u, beta : float
        The optimum, ``u = ln G0``.
    used : ndarray of bool
        The points of the series in the fit.
    predict : callable
        The fitted curve ``d(omega)`` (vectorised, rad/s).
    findings : tuple of Finding
        The method's own warnings so far (the diagnostics follow them).
    cov_override : ndarray, optional
        The method's own covariance of (ln G0, beta) from the error bars (else the Jacobian's).
    law : LawSpec, optional
        The law (default neo-Hookean); with a ``grid``, its parameter was fitted and
        ``law_values`` holds the coordinate's optimum (the problem's third parameter).
    law_values : tuple of float, optional
        The optimum of the problem's parameters after ``(ln G0, beta)``.
    suggest_law_auto : bool, optional
        Whether a neo-Hookean fit that the data reject says to compare the laws (not when it
        is one of a comparison).
    intervals : bool, optional
        Whether to find the profile-likelihood intervals (else nan: ``FitOptions.intervals``).
    """

    method: str
    coefficients: str
    problem: LeastSquaresProblem
    model: ElasticModel
    u: float
    beta: float
    used: np.ndarray
    predict: Callable[[np.ndarray], np.ndarray]
    findings: tuple[Finding, ...]
    cov_override: np.ndarray | None = None
    law: LawSpec = field(default_factory=LawSpec)
    law_values: tuple[float, ...] = ()
    suggest_law_auto: bool = True
    intervals: bool = True


@dataclass(frozen=True, eq=False)
class _Errors:
    """The optimum's chi² and errors (:func:`_errors`)."""

    params: tuple[float, ...]
    n_used: int
    dof: int
    chi2: float
    chi2_bars: float
    scale: ErrorScale
    cov: np.ndarray
    G0: float
    Gamma: float
    stat: StatisticalErrors
    syst: SystematicErrors
    beta_err: float
    G0_err: float
    Gamma_err: float
    correlation_total: float
    G0_int: tuple[float, float]
    Gamma_int: tuple[float, float]
    degenerate: bool


def assemble_result(opt: Optimum, series: MeasuredSeries, inputs: FitInputs) -> FitResult:
    """Errors, intervals, chi² and diagnostics of ``opt``; the method adds its own fields
    (``dataclasses.replace``)."""
    errors = _errors(opt, series, inputs)
    law = _law_parameters(
        opt,
        opt.problem,
        errors.params,
        cov=errors.cov,
        syst=errors.syst,
        chi2=errors.chi2_bars,
        scale=errors.scale,
        weighted=series.weighted,
    )
    # Residuals of all points (unused ones too, against the fitted curve).
    d_fit_all = opt.predict(series.omega_rad_s)
    resid = series.aspect_ratio - d_fit_all
    norm = _normalized_residuals(resid, series, inputs, errors.scale)
    alpha_all = inputs.alpha(series.omega_rad_s, G0_Pa=errors.G0)
    warnings = [*opt.findings, *([_DEGENERATE] if errors.degenerate else [])]
    figures = _figures(opt, series, errors, norm=norm, alpha_all=alpha_all)
    if series.weighted:
        chi2_rest, dof_rest = _without_worst(opt.problem, errors.params, inputs)
        figures = replace(figures, chi2_without_worst=chi2_rest, dof_without_worst=dof_rest)
    warnings += diagnose(figures)
    return FitResult(
        method=opt.method,
        coefficients=opt.coefficients,
        G0_Pa=errors.G0,
        G0_err_Pa=errors.G0_err,
        G0_stat_err_Pa=errors.stat.G0,
        G0_sys_err_Pa=errors.syst.G0,
        Gamma_N_m=errors.Gamma,
        Gamma_err_N_m=errors.Gamma_err,
        Gamma_stat_err_N_m=errors.stat.Gamma,
        Gamma_sys_err_N_m=errors.syst.Gamma,
        beta=opt.beta,
        beta_err=errors.beta_err,
        G0_interval_Pa=tuple(errors.G0_int),
        Gamma_interval_N_m=tuple(errors.Gamma_int),
        correlation=errors.stat.correlation,
        correlation_total=errors.correlation_total,
        chi2=errors.chi2,
        reduced_chi2=errors.chi2 / errors.dof if errors.dof > 0 else math.nan,
        n_points=int(series.aspect_ratio.size),
        n_used=errors.n_used,
        dof=errors.dof,
        weighted=series.weighted,
        stat_error_scale=math.sqrt(errors.scale.birge2),
        aspect_ratio_rel_sys=inputs.aspect_ratio_rel_sys,
        aspect_ratio_rel_floor=inputs.aspect_ratio_rel_floor if series.weighted else 0.0,
        R0_m=inputs.R0_m,
        R0_err_m=inputs.R0_err_m,
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
        delta_rho_err_kg_m3=inputs.delta_rho_err_kg_m3,
        rpm_rel_err=inputs.rpm_rel_err,
        omega_rad_s=series.omega_rad_s,
        aspect_ratio=series.aspect_ratio,
        aspect_ratio_err=series.aspect_ratio_err,
        aspect_ratio_fit=d_fit_all,
        residuals=resid,
        normalized_residuals=norm,
        alpha=alpha_all,
        used=opt.used,
        findings=tuple(warnings),
        law=law.law,
        law_params=law.values,
        law_params_err=law.errors,
        law_params_interval=law.intervals,
        systematic_parts=errors.syst.parts,
        _predict=opt.predict,
    )


def _errors(opt: Optimum, series: MeasuredSeries, inputs: FitInputs) -> _Errors:
    """chi² and the error scale, the covariance, the statistical and systematic errors and the
    profile-likelihood intervals at the optimum (a singular Jacobian: nan covariance)."""
    problem, u, beta = opt.problem, opt.u, opt.beta
    R0 = inputs.R0_m
    params = (u, beta, *opt.law_values)
    n_used = int(opt.used.sum())
    dof = n_used - len(params)
    chi2_bars = problem.chi2(params)
    chi2 = _judged_chi2(problem, params, inputs) if series.weighted else chi2_bars
    scale = error_scale(chi2, dof, weighted=series.weighted)
    J = problem.jacobian(params)
    cov = parameter_covariance(J, scale, override=opt.cov_override)
    degenerate = cov is None
    if degenerate:
        cov = np.full((len(params), len(params)), np.nan)
    G0 = math.exp(u)
    Gamma = beta * R0 * G0
    stat = statistical_errors(cov, G0_Pa=G0, beta=beta, R0_m=R0)
    syst = systematic_errors(inputs, problem, J, G0_Pa=G0, Gamma_N_m=Gamma, beta=beta)
    G0_err, Gamma_err, corr_tot = total_errors(stat, syst)
    G0_int = Gamma_int = (math.nan, math.nan)
    if opt.intervals:
        G0_int, Gamma_int = profile_intervals(
            problem,
            u=u,
            beta=beta,
            chi2=chi2_bars,
            scale=scale,
            var_u=cov[0, 0],
            Gamma_stat=stat.Gamma,
            weighted=series.weighted,
            n_used=n_used,
            rest=opt.law_values,
        )
    return _Errors(
        params=params,
        n_used=n_used,
        dof=dof,
        chi2=chi2,
        chi2_bars=chi2_bars,
        scale=scale,
        cov=cov,
        G0=G0,
        Gamma=Gamma,
        stat=stat,
        syst=syst,
        beta_err=math.sqrt(max(cov[1, 1] + syst.var_beta_shape, 0.0)),
        G0_err=G0_err,
        Gamma_err=Gamma_err,
        correlation_total=corr_tot,
        G0_int=G0_int,
        Gamma_int=Gamma_int,
        degenerate=degenerate,
    )


def _judged_residuals(
    problem: LeastSquaresProblem, params: tuple[float, ...], inputs: FitInputs
) -> np.ndarray:
    """The fitted points' residuals over the errors they really have (their bars and the
    per-point floor, :func:`~sdt_pipeline.fit.inputs.point_sigma`)."""
    raw = problem.residuals(params) * problem.sigma
    return raw / point_sigma(problem.sigma, problem.d, rel_floor=inputs.aspect_ratio_rel_floor)


def _judged_chi2(problem: LeastSquaresProblem, params: tuple[float, ...], inputs: FitInputs):
    """chi² of :func:`_judged_residuals`."""
    r = _judged_residuals(problem, params, inputs)
    return float(r @ r)


def _without_worst(
    problem: LeastSquaresProblem, params: tuple[float, ...], inputs: FitInputs
) -> tuple[float | None, int]:
    """chi² (judged) and dof of the fitted points refitted without the one of largest
    residual, when that one dominates chi² (:func:`~sdt_pipeline.fit.diagnostics.
    one_point_dominates`; a bad point or a wrong law?); ``(None, 0)`` otherwise."""
    r = _judged_residuals(problem, params, inputs)
    dof = r.size - 1 - len(params)
    if dof <= 0 or not one_point_dominates(r):
        return None, 0
    keep = np.arange(r.size) != int(np.argmax(np.abs(r)))
    rest = LeastSquaresProblem(
        problem.model,
        problem.omega[keep],
        problem.d[keep],
        problem.sigma[keep],
        R0_m=problem.R0_m,
        delta_rho_kg_m3=problem.delta_rho_kg_m3,
    )
    return _judged_chi2(rest, rest.optimum(params), inputs), dof


def _figures(
    opt: Optimum,
    series: MeasuredSeries,
    errors: _Errors,
    *,
    norm: np.ndarray,
    alpha_all: np.ndarray,
) -> FitFigures:
    """What the diagnostics look at."""
    return FitFigures(
        d=series.aspect_ratio,
        used=opt.used,
        norm=norm,
        chi2=errors.chi2,
        dof=errors.dof,
        weighted=series.weighted,
        beta=opt.beta,
        beta_max=opt.model.beta_max,
        alpha_max_fit=float(alpha_all[opt.used].max()),
        alpha_max_model=float(opt.model.alpha_max(opt.beta)),
        Gamma=errors.Gamma,
        Gamma_err=errors.Gamma_err,
        Gamma_int=errors.Gamma_int,
        law=opt.law.law,
        suggest_law_auto=opt.suggest_law_auto,
        omega=series.omega_rad_s,
        chi2_scatter=errors.chi2_bars,
    )


def _law_parameters(
    opt: Optimum,
    problem: LeastSquaresProblem,
    params: tuple[float, ...],
    *,
    cov: np.ndarray,
    syst: SystematicErrors,
    chi2: float,
    scale: ErrorScale,
    weighted: bool,
) -> LawParameters:
    """The law's parameters in their own units: the fixed ones (error nan), and a fitted one
    from its coordinate with the error (statistical and the shape measurement's, as beta's)
    and the profile interval converted (``Jm = 1/q``: ``q = 0`` is ``Jm = inf``)."""
    spec = opt.law
    values = {k: float(v) for k, v in spec.fixed.items()}
    errors = dict.fromkeys(values, math.nan)
    intervals = {k: (math.nan, math.nan) for k in values}
    if spec.grid is not None and opt.law_values:
        grid = spec.grid
        q = opt.law_values[0]
        var_shape = syst.var_rest_shape[0] if syst.var_rest_shape else 0.0
        q_err = math.sqrt(max(cov[2, 2] + var_shape, 0.0)) if math.isfinite(cov[2, 2]) else math.nan
        q_lo = q_hi = math.nan
        if opt.intervals:
            q_lo, q_hi = law_intervals(
                problem,
                params,
                cov=cov,
                chi2=chi2,
                scale=scale,
                weighted=weighted,
                n_used=int(opt.used.sum()),
            )[0]
        value = grid.to_parameter(q)
        values[grid.parameter] = value
        # d value / dq: 1 for the parameter itself, -1/q**2 for its inverse
        slope = (1.0 / q**2 if q > 0 else math.nan) if grid.inverse else 1.0
        errors[grid.parameter] = q_err * slope
        ends = [grid.to_parameter(x) if math.isfinite(x) else math.nan for x in (q_lo, q_hi)]
        intervals[grid.parameter] = (ends[1], ends[0]) if grid.inverse else (ends[0], ends[1])
    return LawParameters(law=spec.law, values=values, errors=errors, intervals=intervals)


def _normalized_residuals(
    resid: np.ndarray, series: MeasuredSeries, inputs: FitInputs, scale: ErrorScale
) -> np.ndarray:
    """Residuals over the point's error (its bar and the per-point floor), or over the
    residual scale when unweighted."""
    if series.weighted:
        err, d = series.aspect_ratio_err, series.aspect_ratio
        return resid / point_sigma(err, d, rel_floor=inputs.aspect_ratio_rel_floor)
    scale2 = scale.scale2
    return resid / math.sqrt(scale2) if math.isfinite(scale2) and scale2 > 0 else resid * math.nan
