"""The ``contour`` method: G0 and Gamma from the whole outline of the steady frames.

The fit itself is :func:`sdt_pipeline.fit.contour.fit_outlines` (all speeds at once: one speed
is enough). This module turns its optimum into a :class:`~sdt_pipeline.fit.result.FitResult`
with errors, checks it (the range of the model, the power of the data, the direct DOLFINx
contour at the optimum) and, with several speeds, fits each speed alone as a consistency check
(:mod:`sdt_pipeline.fit.contour_checks`).

Errors. ``G0 = delta_rho R0² omega² / alpha`` and ``Gamma = beta G0 R0`` with ``alpha``,
``beta`` and ``R0`` (in pixels) from the outline. Statistical: the fit's covariance of
``(ln G0, beta, ln R0)``. Systematic, in quadrature: the edge offset and the refractive index
(their refitted shifts), the pixel size (R0: ``2 eps`` in ln G0, ``3 eps`` in ln Gamma), delta_rho
(1 : 1) and the rpm scale (``2 s`` in both). R0 is fitted (the outline's size), so the
configured or volume R0 is only the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

import solver
from sdt_pipeline.errors import FitError, FitInputError
from sdt_pipeline.fit import laws
from sdt_pipeline.fit.contour import EDGE_SYS_PX, OutlineFit, SpeedOutlines, fit_outlines
from sdt_pipeline.fit.inputs import FitInputs, FitMethod, FitOptions, MeasuredSeries
from sdt_pipeline.fit.result import FitResult
from solver.law_table import LAW_GRIDS, LawTableSlice

__all__ = [
    "G0_FAIL_REL_ERR",
    "GAMMA_WARN_REL_ERR",
    "METHOD",
    "ContourData",
    "ContourErrors",
    "contour_errors",
    "contour_source",
    "fit_contour",
]

#: Above this relative error of Gamma the result carries a warning: the outline barely tells
#: capillary from elastic stiffness (small deformation).
GAMMA_WARN_REL_ERR = 0.2
#: Above this relative error of G0 (or of Gamma, twice it) no number is given: the outline
#: cannot separate alpha and beta (d too close to 1).
G0_FAIL_REL_ERR = 0.25


@dataclass(frozen=True, eq=False)
class ContourData:
    """What the contour method needs besides the d series: the outlines and the optics.

    Attributes
    ----------
    speeds : tuple of SpeedOutlines
        One per speed to fit (any order; matched to the series by omega).
    pixel_size_um, pixel_size_err_um, refractive_index, refractive_index_err : float
    edge_sys_px : float
        1-sigma common offset of the detected edge (px).
    source : str
        Where the outlines come from (for messages).
    """

    speeds: tuple[SpeedOutlines, ...]
    pixel_size_um: float
    refractive_index: float
    pixel_size_err_um: float = 0.0
    refractive_index_err: float = 0.0
    edge_sys_px: float = EDGE_SYS_PX
    source: str = "outlines"


@dataclass(frozen=True)
class ContourErrors:
    """Relative 1-sigma errors of G0 and Gamma and the error of beta, by part."""

    G0_stat: float
    G0_sys: float
    Gamma_stat: float
    Gamma_sys: float
    beta_err: float
    correlation: float
    parts: dict

    @property
    def G0_total(self) -> float:
        return math.hypot(self.G0_stat, self.G0_sys)

    @property
    def Gamma_total(self) -> float:
        return math.hypot(self.Gamma_stat, self.Gamma_sys)


def contour_source(options: FitOptions) -> tuple[object, str, dict]:
    """The model (solver units, with contours), its name and the law's fixed parameters."""
    law = options.law or "neo-hookean"
    if law == laws.AUTO:
        raise FitInputError("method 'contour' takes one law (law 'auto' compares d series)")
    if options.model is not None:
        return options.model, str(getattr(options.model, "name", "model")), {}
    if law == "neo-hookean" or law not in LAW_GRIDS:
        return solver.load_table(), "fe-table", {}
    fixed = laws.fixed_law_params(law, options.law_params)
    table = laws.law_table(law)
    if not fixed:
        raise FitInputError(
            f"method 'contour' needs the {law} parameter {table.parameter} fixed"
            f" (law_params, e.g. {table.parameter}=...)"
        )
    return LawTableSlice(table, table.coordinate(fixed[table.parameter])), f"fe-table-{law}", fixed


def contour_errors(fit: OutlineFit, inputs: FitInputs, data: ContourData) -> ContourErrors:
    """The errors of G0, Gamma and beta from an optimum (see the module docstring)."""
    g = np.array([1.0, 1.0 / max(fit.beta, 1e-12), 1.0])  # d ln Gamma / d(ln G0, beta, ln R0)
    _, drho_rel, rpm_rel = inputs.relative_errors()
    eps = data.pixel_size_err_um / data.pixel_size_um
    parts = {  # (ln G0, ln Gamma, beta) shifts per source
        name: (float(v[0]), float(g @ v), float(v[1])) for name, v in fit.sys.items()
    }
    parts["pixel_size"] = (2 * eps, 3 * eps, 0.0)
    parts["delta_rho"] = (drho_rel, drho_rel, 0.0)
    parts["rpm"] = (2 * rpm_rel, 2 * rpm_rel, 0.0)
    var_G0, var_Gamma = float(fit.cov[0, 0]), float(g @ fit.cov @ g)
    cov_GG = float((fit.cov @ g)[0])
    return ContourErrors(
        G0_stat=math.sqrt(var_G0),
        G0_sys=math.sqrt(sum(p[0] ** 2 for p in parts.values())),
        Gamma_stat=math.sqrt(var_Gamma),
        Gamma_sys=math.sqrt(sum(p[1] ** 2 for p in parts.values())),
        beta_err=math.sqrt(float(fit.cov[1, 1]) + sum(p[2] ** 2 for p in parts.values())),
        correlation=cov_GG / math.sqrt(var_G0 * var_Gamma) if var_G0 * var_Gamma > 0 else 0.0,
        parts=parts,
    )


def _ordered(data: ContourData, series: MeasuredSeries) -> tuple[SpeedOutlines, ...]:
    """The outlines in the series' order (one per point, matched by omega)."""
    out = []
    for w in series.omega_rad_s:
        hit = [s for s in data.speeds if math.isclose(s.omega_rad_s, w, rel_tol=1e-9)]
        if not hit:
            raise FitInputError(
                f"{data.source}: no outlines for the speed at omega = {w:.6g} rad/s"
                " (method 'contour' needs the steady frames' edge points of every speed)"
            )
        out.append(hit[0])
    return tuple(out)


def _power_failure(err: ContourErrors, d: np.ndarray) -> str:
    if err.G0_total > G0_FAIL_REL_ERR or err.Gamma_total > 2 * G0_FAIL_REL_ERR:
        return (
            f"the outline at d = {np.max(d):.3g} does not separate G0 and Gamma (relative errors"
            f" {err.G0_total:.0%} and {err.Gamma_total:.0%}): too little deformation for"
            " a contour fit; measure a faster speed or use a d series (method 'forward')"
        )
    return ""


def fit_contour(series: MeasuredSeries, inputs: FitInputs, options: FitOptions) -> FitResult:
    """The contour method (see the module docstring); options ``contours``, ``law``,
    ``law_params``, ``model``, ``fe_check``."""
    data = options.contours
    if data is None:
        raise FitInputError(
            f"{series.source}: method 'contour' needs the edge points of the steady frames"
            " (sdt-analyze --method contour gathers them)"
        )
    source, name, fixed = contour_source(options)
    speeds = _ordered(data, series)
    fit = fit_outlines(
        speeds,
        source=source,
        pixel_size_um=data.pixel_size_um,
        refractive_index=data.refractive_index,
        refractive_index_err=data.refractive_index_err,
        R0_m=inputs.R0_m,
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
        edge_sys_px=data.edge_sys_px,
    )
    if fit.at_table_top:
        raise FitError(
            f"the outline is more deformed than the model table reaches (d > "
            f"{float(source.aspect_ratio(source.alpha_max(fit.beta), fit.beta)):.3g} at beta ="
            f" {fit.beta:.3g}): no contour fit beyond the table"
        )
    if fit.at_beta_max:
        raise FitError(
            f"the outline's best beta is at the model table's largest ({source.beta_max:g}):"
            " Gamma / (G0 R0) beyond the table, no contour fit"
        )
    err = contour_errors(fit, inputs, data)
    failure = _power_failure(err, series.aspect_ratio)
    if failure:
        raise FitError(failure)
    warnings = list(series.notes)
    if err.Gamma_total > GAMMA_WARN_REL_ERR:
        warnings.append(
            f"Gamma is poorly constrained by the outline (±{err.Gamma_total:.0%}): little"
            " deformation; a faster speed fixes it better"
        )
    from sdt_pipeline.fit.contour_checks import check_fe_contour, speed_consistency

    warnings += check_fe_contour(fit, source, data, options)
    result = _result(fit, err, series, inputs, source, name, fixed, warnings)
    if len(speeds) > 1:
        result = speed_consistency(result, speeds, source, inputs, data)
    return result


def _result(fit, err, series, inputs, source, name, fixed, warnings) -> FitResult:
    G0, R0 = fit.G0_Pa, fit.R0_m
    Gamma = fit.beta * G0 * R0
    d_fit = np.asarray(source.aspect_ratio(fit.alpha, fit.beta), dtype=float)
    resid = series.aspect_ratio - d_fit
    scale = float(np.sqrt(np.mean(resid**2))) or 1.0
    w = np.exp(np.array([-1.0, 1.0]) * err.G0_stat)
    wg = np.exp(np.array([-1.0, 1.0]) * err.Gamma_stat)
    k = inputs.delta_rho_kg_m3 * R0**2

    def predict(omega: np.ndarray) -> np.ndarray:
        return np.asarray(source.aspect_ratio(k * omega**2 / G0, fit.beta), dtype=float)

    def contour(omega: float) -> np.ndarray:
        return np.asarray(source.contour(k * omega**2 / G0, fit.beta)) * R0 * 1e6

    return FitResult(
        method=METHOD.name,
        coefficients=name,
        G0_Pa=G0,
        G0_err_Pa=G0 * err.G0_total,
        G0_stat_err_Pa=G0 * err.G0_stat,
        G0_sys_err_Pa=G0 * err.G0_sys,
        Gamma_N_m=Gamma,
        Gamma_err_N_m=Gamma * err.Gamma_total,
        Gamma_stat_err_N_m=Gamma * err.Gamma_stat,
        Gamma_sys_err_N_m=Gamma * err.Gamma_sys,
        beta=fit.beta,
        beta_err=err.beta_err,
        G0_interval_Pa=tuple(G0 * w),
        Gamma_interval_N_m=tuple(Gamma * wg),
        correlation=err.correlation,
        correlation_total=err.correlation,
        chi2=float(fit.n_points - 3 - 3 * fit.n_frames),
        reduced_chi2=1.0,
        n_points=series.aspect_ratio.size,
        n_used=series.aspect_ratio.size,
        dof=int(fit.n_points - 3 - 3 * fit.n_frames),
        weighted=False,
        R0_m=R0,
        R0_err_m=R0 * math.hypot(math.sqrt(fit.cov[2, 2]), fit.sys["edge"][2]),
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
        delta_rho_err_kg_m3=inputs.delta_rho_err_kg_m3,
        rpm_rel_err=inputs.rpm_rel_err,
        omega_rad_s=series.omega_rad_s,
        aspect_ratio=series.aspect_ratio,
        aspect_ratio_err=series.aspect_ratio_err,
        aspect_ratio_fit=d_fit,
        residuals=resid,
        normalized_residuals=resid / scale,
        alpha=fit.alpha,
        used=np.ones(series.aspect_ratio.size, dtype=bool),
        warnings=tuple(warnings),
        law=getattr(source, "provenance", {}).get("law", "neo-hookean")
        if not fixed
        else _law_name(name),
        law_params=dict(fixed),
        _predict=predict,
        _contour=contour,
    )


def _law_name(name: str) -> str:
    return name.removeprefix("fe-table-")


def with_warnings(result: FitResult, extra: list[str]) -> FitResult:
    """``result`` with ``extra`` warnings appended."""
    return replace(result, warnings=(*result.warnings, *extra))


METHOD = FitMethod(
    name="contour",
    summary="least squares of the steady frames' whole outlines against the model's contour"
    " (one speed is enough)",
    fit=fit_contour,
    min_points=1,
)
