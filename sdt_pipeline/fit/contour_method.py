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

from sdt_pipeline.errors import FitError, FitInputError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit import law_options, laws
from sdt_pipeline.fit.contour import (
    EDGE_OFFSET_MAX_PX,
    EDGE_SYS_PX,
    MISFIT_SYS_PER_PX,
    MISFIT_WARN_PX,
    OFFSET_AIC_GAIN,
    OutlineFit,
    SpeedOutlines,
)
from sdt_pipeline.fit.contour_laws import LawCandidate, choose_law, fit_law, laws_untold_why
from sdt_pipeline.fit.index_bend import LOOKALIKE_WORDS
from sdt_pipeline.fit.inputs import FitInputs, FitMethod, FitOptions, MeasuredSeries
from sdt_pipeline.fit.result import FitResult, LawComparison, LawFit

__all__ = [
    "G0_FAIL_REL_ERR",
    "GAMMA_WARN_REL_ERR",
    "METHOD",
    "MISFIT_SYS_PER_PX",
    "MISFIT_WARN_PX",
    "ContourData",
    "ContourErrors",
    "contour_errors",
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


def contour_errors(fit: OutlineFit, inputs: FitInputs, data: ContourData) -> ContourErrors:
    """The errors of G0, Gamma and beta from an optimum (see the module docstring)."""
    g = np.array([1.0, 1.0 / max(fit.beta, 1e-12), 1.0])  # d ln Gamma / d(ln G0, beta, ln R0)
    drho_rel = inputs.delta_rho_err_kg_m3 / inputs.delta_rho_kg_m3
    rpm_rel = inputs.rpm_rel_err
    eps = data.pixel_size_err_um / data.pixel_size_um
    parts = {  # (ln G0, ln Gamma, beta) shifts per source
        name: (float(v[0]), float(g @ v), float(v[1])) for name, v in fit.sys.items()
    }
    shape = MISFIT_SYS_PER_PX * float(np.nanmax(fit.misfit_px))
    parts["edge_shape"] = (shape, shape, shape * fit.beta)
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
        if not hit[0].points_px_rc:
            raise FitError(
                f"{data.source}: {hit[0].label}: no steady, usable frame with edge points to fit"
                " the outline to"
            )
        out.append(hit[0])
    return tuple(out)


def fit_contour(series: MeasuredSeries, inputs: FitInputs, options: FitOptions) -> FitResult:
    """The contour method (see the module docstring); options ``contours``, ``law``,
    ``law_params``, ``model``, ``fe_check``."""
    data = options.contours
    if data is None:
        raise FitInputError(
            f"{series.source}: method 'contour' needs the edge points of the steady frames"
            " (sdt-analyze --method contour gathers them)"
        )
    speeds = _ordered(data, series)
    fit_kwargs = dict(
        pixel_size_um=data.pixel_size_um,
        refractive_index=data.refractive_index,
        refractive_index_err=data.refractive_index_err,
        R0_m=inputs.R0_m,
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
        edge_sys_px=data.edge_sys_px,
    )
    law = options.law or "neo-hookean"
    if law == law_options.AUTO:
        cand, ranked, failed, told = choose_law(speeds, options.law_params, fit_kwargs)
    else:
        cand = fit_law(speeds, law, options.law_params, fit_kwargs, model=options.model)
    warnings = [*series.notes, *_checked(cand, series)]
    misfit = float(np.nanmax(cand.fit.misfit_px))
    if misfit > MISFIT_WARN_PX:
        warnings.append(
            Finding(
                "contour_misfit",
                "warning",
                f"the detected outline departs from the {cand.law} model's by {misfit:.2g} px rms"
                " in its shape (averaged over the frames): another law (--law auto compares them"
                " on the outline), or an edge the edge model does not describe (a silhouette, a"
                " bright rim, compression); the errors include"
                f" {MISFIT_SYS_PER_PX * misfit:.1%} for it",
                ("model.law",),
                "outline departs from the model",
            )
        )
    from sdt_pipeline.fit.contour_checks import check_fe_contour, speed_consistency

    warnings += check_fe_contour(cand.fit, cand.source, data, options)
    err = contour_errors(cand.fit, inputs, data)
    result = _result(cand, err, series, inputs, warnings)
    if law == law_options.AUTO:
        result = _with_law_comparison(result, ranked, failed, series, inputs, data, told)
    elif options.law is None and options.law_systematic:
        result = _with_other_laws(result, cand, speeds, fit_kwargs, inputs, data, series)
    if len(speeds) > 1:
        result = speed_consistency(result, speeds, cand.source, inputs, data)
    return _with_d_fit(result, series, inputs, options)


def _with_d_fit(result: FitResult, series, inputs, options) -> FitResult:
    """The d(omega) fit of the same series beside the contour fit (``contour["d_fit"]``),
    when it has the speeds for it; its failure is recorded, not raised."""
    from sdt_pipeline.fit import forward  # the default method, for the comparison

    if series.aspect_ratio.size < forward.METHOD.min_points or options.law == law_options.AUTO:
        return result
    try:
        d = forward.fit_forward(series, inputs, replace(options, fe_check=False, contours=None))
        entry = {
            "G0_Pa": d.G0_Pa,
            "G0_err_Pa": d.G0_err_Pa,
            "Gamma_mN_m": d.Gamma_mN_m,
            "Gamma_err_mN_m": d.Gamma_err_mN_m,
            "law": d.law,
        }
    except (FitError, FitInputError) as exc:
        entry = {"error": str(exc)}
    return replace(result, contour={**(result.contour or {}), "d_fit": entry})


#: Frames (over all speeds) the other laws are weighed on when no law is stated: their
#: outline's shape, not its noise, decides, and each law costs about 15 fits.
LAW_WEIGH_FRAMES = 6


def _fewer_frames(speeds: tuple[SpeedOutlines, ...]) -> tuple[SpeedOutlines, ...]:
    """At most :data:`LAW_WEIGH_FRAMES` frames in all, spread over each speed's frames."""
    per = max(1, LAW_WEIGH_FRAMES // len(speeds))
    out = []
    for s in speeds:
        pick = np.unique(np.linspace(0, len(s.points_px_rc) - 1, per).round().astype(int))
        points = tuple(s.points_px_rc[i] for i in pick)
        out.append(replace(s, points_px_rc=points, poses=np.asarray(s.poses)[pick]))
    return tuple(out)


def _with_other_laws(result, cand, speeds, fit_kwargs, inputs, data, series) -> FitResult:
    """A fit without a stated law with what the other laws say on the outline in its errors
    (as :func:`sdt_pipeline.fit.laws.with_law_systematic` for the d series): a law better by
    :data:`~sdt_pipeline.fit.laws.AIC_INDISTINGUISHABLE` or more puts the differences of G0
    and Gamma to its fit into the systematic errors with a warning (``law_misfit``); laws the
    outline cannot tell apart put half their spread (information)."""
    try:
        offsets = cand.fit.edge_offsets_fitted  # the optics' choice, on all the frames
        _, ranked, _, told = choose_law(_fewer_frames(speeds), {}, fit_kwargs, offsets)
    except (FitError, FitInputError):
        return result
    own = next((d for c, d in ranked if c.law == cand.law), 0.0)
    top = min(ranked, key=lambda cd: cd[1])[0]
    other = _result(top, contour_errors(top.fit, inputs, data), series, inputs, [])
    if own >= laws.AIC_INDISTINGUISHABLE and told:
        dG0, dGamma = abs(other.G0_Pa - result.G0_Pa), abs(other.Gamma_N_m - result.Gamma_N_m)
        params = "".join(f", {k} = {v:.3g}" for k, v in other.law_params.items())
        message = (
            f"model misfit: on the outline {top.law}{params} fits better than {cand.law} (AIC"
            f" lower by {own:.3g}) with G0 = {other.G0_Pa:.4g} Pa and Gamma ="
            f" {other.Gamma_mN_m:.4g} mN/m; the differences (G0 {dG0:.2g} Pa, Gamma"
            f" {1e3 * dGamma:.2g} mN/m) are included in the systematic errors; {LOOKALIKE_WORDS},"
            " then fit with --law auto, or state the law ([model] law)"
        )
        short = f"model misfit in the errors ({top.law} fits better: check [optics], --law auto)"
        keys = ("model.law", "optics.refractive_index")
        found = Finding("law_misfit", "warning", message, keys, short)
        return laws.with_systematic(result, dG0, dGamma, found)
    close = [
        _result(c, contour_errors(c.fit, inputs, data), series, inputs, [])
        for c, d in ranked
        if (d < laws.AIC_INDISTINGUISHABLE or not told) and c.law != cand.law
    ]
    dG0 = 0.5 * float(np.ptp([result.G0_Pa, *(r.G0_Pa for r in close)]))
    dGamma = 0.5 * float(np.ptp([result.Gamma_N_m, *(r.Gamma_N_m for r in close)]))
    if not close or not (dG0 > 0 or dGamma > 0):
        return result
    message = (
        f"the outline cannot tell the {cand.law} law from"
        f" {', '.join(sorted({r.law for r in close}))} ("
        + (
            f"ΔAIC < {laws.AIC_INDISTINGUISHABLE:g}"
            if told
            else laws_untold_why([c for c, _ in ranked])
        )
        + "):"
        f" half their spread (G0 ± {dG0:.2g} Pa, Gamma ± {1e3 * dGamma:.2g} mN/m) is included"
        " in the errors as a model systematic; state the law ([model] law, --law) if it is known"
    )
    short = "the laws are indistinguishable (model spread in the errors)"
    found = Finding("laws_indistinguishable", "info", message, ("model.law",), short)
    return laws.with_systematic(result, dG0, dGamma, found)


def _checked(cand: LawCandidate, series: MeasuredSeries) -> list[Finding]:
    """Failures (raised) where the outline leaves the model's range or cannot tell G0 from
    Gamma; the warning of a poorly constrained Gamma."""
    fit, source = cand.fit, cand.source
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
    g = np.array([1.0, 1.0 / max(fit.beta, 1e-12), 1.0])
    # every edge source (the common offset, the outline's varying parts at its misfit): at
    # coarse pixels and small d the varying parts alone leave G0 undetermined
    edge = [np.asarray(v) for k, v in fit.sys.items() if k.startswith("edge")]
    stat_G0 = math.sqrt(fit.cov[0, 0] + sum(e[0] ** 2 for e in edge))
    stat_Gamma = math.sqrt(g @ fit.cov @ g + sum((g @ e) ** 2 for e in edge))
    if stat_G0 > G0_FAIL_REL_ERR or stat_Gamma > 2 * G0_FAIL_REL_ERR:
        raise FitError(
            f"the outline at d = {np.max(series.aspect_ratio):.3g} does not separate G0 and"
            f" Gamma (relative errors {stat_G0:.0%} and {stat_Gamma:.0%}): too little"
            " deformation for a contour fit; measure a faster speed or fit a d series"
            " (method 'forward')"
        )
    if stat_Gamma > GAMMA_WARN_REL_ERR:
        message = (
            f"Gamma is poorly constrained by the outline (±{stat_Gamma:.0%}): little"
            " deformation; a faster speed fixes it better"
        )
        return [Finding("contour_gamma_loose", "warning", message, (), "Γ poorly constrained")]
    return []


def _with_law_comparison(result, ranked, failed, series, inputs, data, told) -> FitResult:
    """The chosen law's result with the comparison of the laws on the outline, its verdict
    and (when laws are not told apart) half their spread as a model systematic."""
    fits = tuple(
        LawFit(
            result=_result(c, contour_errors(c.fit, inputs, data), series, inputs, []),
            n_fitted=c.n_fitted,
            aic=float(d),
            delta_aic=float(d),
        )
        for c, d in ranked
    )
    close = [f for f in fits if f.delta_aic < laws.AIC_INDISTINGUISHABLE or not told]
    dG0 = 0.5 * float(np.ptp([f.result.G0_Pa for f in close]))
    dGamma = 0.5 * float(np.ptp([f.result.Gamma_N_m for f in close]))
    ranking = ", ".join(f"{f.law} {f.delta_aic:+.1f}" for f in sorted(fits, key=lambda f: f.aic))
    skipped = f"; not fitted: {', '.join(failed)}" if failed else ""
    if len(close) > 1:
        why = (
            f"ΔAIC < {laws.AIC_INDISTINGUISHABLE:g} among {', '.join(f.law for f in close)}"
            if told
            else laws_untold_why([c for c, _ in ranked])
        )
        verdict = (
            f"the outline cannot tell the elastic laws apart ({why}; ΔAIC:"
            f" {ranking}): {result.law} is reported, the spread (G0 ± {dG0:.2g} Pa, Gamma ±"
            f" {1e3 * dGamma:.2g} mN/m) included in the errors{skipped}"
        )
    else:
        verdict = (
            f"law comparison on the outline (AIC): {result.law} is preferred; ΔAIC:"
            f" {ranking}{skipped}"
        )
    comparison = LawComparison(
        fits=fits,
        chosen=result.law,
        indistinguishable=tuple(f.law for f in close),
        G0_spread_Pa=dG0,
        Gamma_spread_N_m=dGamma,
        verdict=verdict,
    )
    found = Finding("law_chosen", "info", verdict, (), "law chosen on the outline")
    return replace(laws.with_systematic(result, dG0, dGamma, found), law_comparison=comparison)


def _result(cand: LawCandidate, err, series, inputs, warnings) -> FitResult:
    """The FitResult of one law's contour fit."""
    fit, source = cand.fit, cand.source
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
        coefficients=cand.name,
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
        findings=tuple(warnings),
        law=cand.law,
        law_params=dict(cand.law_params),
        law_params_err=dict(cand.law_params_err),
        contour={
            "rms_px": fit.rms_px,
            "tau": fit.tau,
            "n_edge_points": fit.n_points,
            "n_frames": fit.n_frames,
            "n_outliers": fit.n_outliers,
            "misfit_px_per_speed": [float(v) for v in fit.misfit_px],
            "error_parts": {k: list(v) for k, v in err.parts.items()},
            "residual_rms_px_per_speed": [float(v) for v in fit.residual_rms_px],
            "edge_offsets": _offsets_entry(fit),
        },
        _predict=predict,
        _contour=contour,
    )


def _offsets_entry(fit: OutlineFit) -> dict:
    """fit.json's word on the edge offsets: fitted or held at 0, and the free fit's values."""
    (common, oblique), (common_err, oblique_err) = fit.edge_offset_px, fit.edge_offset_err_px
    cal = fit.edge_offset_calibrated  # the common offset's prior (None: 0 ± 2 px)
    prior = (
        f"; the common offset's prior {cal[0]:.2f} ± {cal[1]:.2f} px, calibrated on the edge"
        " profiles"
        if cal
        else ""
    )
    return {
        "fitted": bool(fit.edge_offsets_fitted),
        "why": f"the data ask for them (AIC gain > {OFFSET_AIC_GAIN:g}){prior}"
        if fit.edge_offsets_fitted
        else f"held at 0: the free fit's exceed {EDGE_OFFSET_MAX_PX:g} px (or do not converge),"
        " no edge's error: the outline's shape is not one the model describes (one changing?)"
        if fit.edge_offsets_refused
        else f"held at 0: freeing them gains less than {OFFSET_AIC_GAIN:g} in AIC (the edge"
        " model describes the edge); a common offset of edge_sys_px is in the errors",
        "refused": bool(fit.edge_offsets_refused),
        "common_px": float(common),
        "common_err_px": float(common_err),
        "oblique_px": float(oblique),
        "oblique_err_px": float(oblique_err),
        "aic_gain": float(fit.edge_offset_aic_gain),
        "calibrated_px": float(cal[0]) if cal else math.nan,
        "calibrated_err_px": float(cal[1]) if cal else math.nan,
    }


def with_warnings(result: FitResult, extra: list[Finding]) -> FitResult:
    """``result`` with ``extra`` findings appended."""
    return replace(result, findings=(*result.findings, *extra))


METHOD = FitMethod(
    name="contour",
    summary="least squares of the steady frames' whole outlines against the model's contour"
    " (one speed is enough; sdt-analyze chooses it by itself for a bead with fewer speeds than"
    " the d series needs). It needs the frames' edge points, which a table of d does not hold:"
    " sdt-analyze only (sdt-fit refuses it)",
    fit=fit_contour,
    min_points=1,
)
