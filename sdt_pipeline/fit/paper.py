"""The ``paper`` method: the two-step method of Carbonaro et al.

A weighted straight line ``d = A omega + B`` through the large-deformation points (d >=
``paper_min_aspect_ratio``), then ``b(beta) = B``, ``G0 = delta_rho (a(beta) R0 / A)²`` and
``Gamma = beta R0 G0``, with a(beta), b(beta) from :func:`solver.ab_coefficients`. Its errors
are the line's, propagated; its profile intervals are those of the asymptote ``d = a(beta)
sqrt(alpha) + b(beta)`` (:class:`AsymptoteLaw`) through the same points, the same model. On
the forward model's own curve at the fitted values the method's bias is estimated
(``paper_bias_*``) and a warning given when it exceeds the statistical error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

import solver
from sdt_pipeline.errors import FitError, FitInputError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.assemble import Optimum, assemble_result
from sdt_pipeline.fit.coefficients import Coefficients
from sdt_pipeline.fit.inputs import (
    MIN_POINTS,
    FitInputs,
    FitMethod,
    FitOptions,
    MeasuredSeries,
    positive,
)
from sdt_pipeline.fit.models import REL_STEP, ElasticModel, ElasticSource
from sdt_pipeline.fit.problem import LeastSquaresProblem
from sdt_pipeline.fit.result import FitResult

__all__ = [
    "COEFFICIENT_SOURCES",
    "METHOD",
    "PAPER_MIN_ASPECT_RATIO",
    "AsymptoteLaw",
    "Coefficients",
    "PaperLine",
    "fit_paper",
]

#: The paper's a(beta), b(beta) were fitted on d in [2.5, 6]; its line uses only those points.
PAPER_MIN_ASPECT_RATIO = 2.5
#: The named a(beta), b(beta) of :func:`solver.ab_coefficients`.
COEFFICIENT_SOURCES = ("fe", "paper")
#: Samples of a(beta), b(beta) behind the asymptote's splines, and the beta range assumed for
#: coefficient objects that do not state one (the paper's FE range).
_ASYMPTOTE_GRID = 1201
_ASYMPTOTE_DEFAULT_BETA_MAX = 12.0


class AsymptoteLaw:
    """The paper's large-deformation law ``d = a(beta) sqrt(alpha) + b(beta)`` in solver units.

    a and b are sampled once on a fine beta grid and interpolated by cubic splines (exact for
    the paper's cubics, ~1e-7 from the FE spline): the profile likelihood evaluates them
    hundreds of times, and that must not cost a spline construction each time.
    """

    def __init__(self, coef: Coefficients) -> None:
        from scipy.interpolate import CubicSpline  # lazy: see solver.law_table

        self.beta_max = float(getattr(coef, "beta_max", _ASYMPTOTE_DEFAULT_BETA_MAX))
        grid = np.linspace(0.0, self.beta_max, _ASYMPTOTE_GRID)
        self._a = CubicSpline(grid, np.asarray(coef.a(grid), dtype=float))
        self._b = CubicSpline(grid, np.asarray(coef.b(grid), dtype=float))
        self._da, self._db = self._a.derivative(), self._b.derivative()

    def aspect_ratio(self, alpha: ArrayLike, beta: ArrayLike) -> np.ndarray:
        """d at ``(alpha, beta)``."""
        return self._a(beta) * np.sqrt(np.asarray(alpha, dtype=float)) + self._b(beta)

    def gradient(self, alpha: ArrayLike, beta: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(dd/dalpha, dd/dbeta)``."""
        s = np.sqrt(np.asarray(alpha, dtype=float))
        with np.errstate(divide="ignore"):
            dd_da = self._a(beta) / (2.0 * s)
        return dd_da, self._da(beta) * s + self._db(beta)


def resolve_coefficients(coefficients: str | Coefficients, source: str) -> tuple[Coefficients, str]:
    """The coefficient object and its name (a name in :data:`COEFFICIENT_SOURCES`, or an
    object with callable ``a``, ``b``, ``beta_for_b``)."""
    if isinstance(coefficients, str):
        if coefficients not in COEFFICIENT_SOURCES:
            raise FitInputError(
                f"{source}: coefficients must be 'fe' or 'paper', got {coefficients!r}"
            )
        return solver.ab_coefficients(coefficients), coefficients
    for attr in ("a", "b", "beta_for_b"):
        if not callable(getattr(coefficients, attr, None)):
            raise TypeError(f"coefficients object lacks a callable .{attr}()")
    return coefficients, str(getattr(coefficients, "source", type(coefficients).__name__))


@dataclass(frozen=True, eq=False)
class PaperLine:
    """The weighted line ``d = A omega + B`` and its inversion: ``cov_AB`` from the weights
    alone (unscaled), ``beta`` with ``b(beta) = B``, ``G0 = k (a(beta) / A)²``."""

    A: float
    B: float
    cov_AB: np.ndarray
    beta: float
    G0: float


def _beta_for_b(coef: Coefficients, B: float, source: str) -> float:
    try:
        beta = float(np.asarray(coef.beta_for_b(B)))
    except (ValueError, ArithmeticError) as exc:
        raise FitError(
            f"{source}: the intercept B = {B:.4g} of the line has no beta with b(beta) = B ({exc})"
        ) from None
    if not math.isfinite(beta) or beta < 0:
        raise FitError(
            f"{source}: the intercept B = {B:.4g} of the line has no beta >= 0 with b(beta) = B"
            " in the range of the coefficients"
        )
    return beta


def fit_line(
    w: np.ndarray, y: np.ndarray, s: np.ndarray, coef: Coefficients, k: float, source: str
) -> PaperLine:
    """Weighted line ``y = A w + B``, then ``b(beta) = B``, ``G0 = k (a(beta) / A)²``."""
    X = np.column_stack([w, np.ones_like(w)]) / s[:, None]
    (A, B), *_ = np.linalg.lstsq(X, y / s, rcond=None)
    cov_AB = np.linalg.inv(X.T @ X)
    if A <= 0:
        raise FitError(f"{source}: the line d = A omega + B has slope A = {A:.3g} <= 0")
    beta = _beta_for_b(coef, float(B), source)
    G0 = k * (float(coef.a(beta)) / A) ** 2
    return PaperLine(A=float(A), B=float(B), cov_AB=cov_AB, beta=beta, G0=G0)


def _parameter_covariance(coef: Coefficients, line: PaperLine, beta_max: float) -> np.ndarray:
    """Covariance of (u = ln G0, beta) from that of (A, B): b(beta) = B and
    u = ln k + 2 ln a(beta) - 2 ln A, differentiated numerically in beta."""
    beta, A = line.beta, line.A
    h = REL_STEP * max(abs(beta), 1.0)
    b_lo, b_hi = max(beta - h, 0.0), min(beta + h, beta_max)
    db = (float(coef.b(b_hi)) - float(coef.b(b_lo))) / (b_hi - b_lo)
    da = (float(coef.a(b_hi)) - float(coef.a(b_lo))) / (b_hi - b_lo)
    dbeta_dB = 1.0 / db
    du_dbeta = 2.0 * da / float(coef.a(beta))
    Jt = np.array([[-2.0 / A, du_dbeta * dbeta_dB], [0.0, dbeta_dB]])
    return Jt @ line.cov_AB @ Jt.T


def paper_bias(
    model: ElasticSource | ElasticModel | None,
    w: np.ndarray,
    s: np.ndarray,
    coef: Coefficients,
    inputs: FitInputs,
    G0: float,
    beta: float,
) -> tuple[float, float] | None:
    """Relative bias of the paper method at (G0, beta): what it returns, on the forward
    model's own curve d(alpha(omega), beta) at the used omegas, minus the truth.

    None when the forward model is unavailable or the curve leaves its range.
    """
    try:
        table = (
            model
            if isinstance(model, ElasticModel)
            else ElasticModel(solver.load_table() if model is None else model, name="forward")
        )
        if math.isfinite(table.beta_max) and beta > table.beta_max:
            return None
        alpha = inputs.alpha(w, G0_Pa=G0)
        if np.any(alpha > table.alpha_max(beta)):
            return None
        y = table.d(alpha, beta)
        line = fit_line(w, y, s, coef, inputs.k_kg_m, "model curve")
    except (FileNotFoundError, ValueError, FitError):
        return None
    return line.G0 / G0 - 1.0, (line.beta * line.G0) / (beta * G0) - 1.0 if beta > 0 else math.nan


def _bias_warnings(bias: tuple[float, float], rel_G0: float) -> list[Finding]:
    if not abs(bias[0]) > rel_G0:  # nan: no warning
        return []
    message = (
        f"the straight line is only an approximation of the FE curve: on the model's"
        f" own curve at the fitted values this method returns G0 off by {bias[0]:+.1%}"
        f" and Gamma by {bias[1]:+.1%}, more than the statistical error"
        f" ({rel_G0:.1%} in G0); prefer method 'forward'"
    )
    short = f"paper method biased by {bias[0]:+.1%} in G0"
    return [Finding("paper_bias", "warning", message, ("method",), short)]


def _used_points(series: MeasuredSeries, d_threshold: float) -> np.ndarray:
    used = series.aspect_ratio >= d_threshold
    n_used = int(used.sum())
    if n_used < MIN_POINTS:
        raise FitError(
            f"{series.source}: the paper method fits a line through the points with d >="
            f" {d_threshold:g}, and only {n_used} of {series.aspect_ratio.size} reach it (needs"
            f" {MIN_POINTS}); use method 'forward', or lower paper_min_aspect_ratio (sdt-fit"
            " --min-d; sdt-analyze keeps the paper's range: use its --method forward)"
        )
    return used


def fit_paper(series: MeasuredSeries, inputs: FitInputs, options: FitOptions) -> FitResult:
    """The paper method (see the module docstring); options ``coefficients``,
    ``paper_min_aspect_ratio``, ``model`` (for the bias estimate and the contours)."""
    coef, coef_name = resolve_coefficients(options.coefficients, series.source)
    d_threshold = positive("paper_min_aspect_ratio", options.paper_min_aspect_ratio)
    used = _used_points(series, d_threshold)
    n_used = int(used.sum())
    w, y, s = series.omega_rad_s[used], series.aspect_ratio[used], series.sigma[used]
    k = inputs.k_kg_m
    line = fit_line(w, y, s, coef, k, series.source)
    A, B, beta, G0 = line.A, line.B, line.beta, line.G0
    if not series.weighted:
        res = y - (A * w + B)
        line = replace(line, cov_AB=line.cov_AB * (float(res @ res) / (n_used - 2)))
    cov_AB = line.cov_AB
    beta_max = float(getattr(coef, "beta_max", math.inf))
    cov = _parameter_covariance(coef, line, beta_max)
    m = ElasticModel(
        AsymptoteLaw(coef), name=f"asymptote-{coef_name}", beta_max=beta_max, alpha_cap=math.inf
    )
    problem = LeastSquaresProblem(
        m, w, y, s, R0_m=inputs.R0_m, delta_rho_kg_m3=inputs.delta_rho_kg_m3
    )

    def predict(ww: np.ndarray) -> np.ndarray:
        return A * ww + B

    model = options.model

    def contour(ww: float) -> np.ndarray:
        shapes = solver.load_table() if model is None else model
        return np.asarray(shapes.contour(inputs.alpha(ww, G0_Pa=G0), beta)) * inputs.R0_m * 1e6

    warnings = list(series.notes)
    bias = paper_bias(model, w, s, coef, inputs, G0, beta)
    if bias is not None:
        warnings.extend(_bias_warnings(bias, math.sqrt(cov[0, 0])))
    else:
        bias = (math.nan, math.nan)
    optimum = Optimum(
        method=METHOD.name,
        coefficients=coef_name,
        problem=problem,
        model=m,
        u=math.log(G0),
        beta=beta,
        used=used,
        predict=predict,
        findings=tuple(warnings),
        cov_override=cov,
    )
    sA, sB = math.sqrt(cov_AB[0, 0]), math.sqrt(cov_AB[1, 1])
    return replace(
        assemble_result(optimum, series, inputs),
        A_s=A,
        A_err_s=sA,
        B=B,
        B_err=sB,
        AB_correlation=float(cov_AB[0, 1] / (sA * sB)),
        paper_bias_G0_rel=bias[0],
        paper_bias_Gamma_rel=bias[1],
        _contour=contour if _has_contour(model) else None,
    )


def _has_contour(model: ElasticSource | ElasticModel | None) -> bool:
    if isinstance(model, ElasticModel):
        return model.has_contour
    return model is None or hasattr(model, "contour")


METHOD = FitMethod(
    name="paper",
    summary="the paper's two-step method: a straight line d = A omega + B through the large"
    " deformations, then b(beta) = B and a(beta)",
    fit=fit_paper,
)
