"""Checks of a contour fit: the direct DOLFINx contour at the optimum, and each speed alone.

:func:`check_fe_contour` solves the law at the fitted ``(alpha_s, beta)`` (one sweep) and
measures how far the table's interpolated outline lies from it, in pixels along the normal; a
distance not small against the edge's systematic offset is a warning.

:func:`speed_consistency` fits every speed alone (one speed fixes G0 and Gamma from its
outline) and compares: the speeds of one bead must agree. A disagreement beyond the errors
(chi² of the speeds about the weighted mean, p < :data:`CONSISTENCY_P_VALUE`) is a warning
naming its likely cause: a trend of G0 with omega that one refractive-index error explains
(the across-axis scale changes the outline differently at each d), else a wrong law (the law's
stiffening with strain) or a bead not in equilibrium (speeds measured before the shape settled).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

import solver
from sdt_pipeline.errors import FitError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.contour import MISFIT_SYS_PER_PX, OutlineFit, SpeedOutlines, fit_outlines
from sdt_pipeline.fit.contour_model import apparent_outline, normal_distances_px
from sdt_pipeline.fit.result import FitResult

__all__ = [
    "CONSISTENCY_P_VALUE",
    "FE_CONTOUR_FRACTION",
    "check_fe_contour",
    "outline_distance_px",
    "speed_consistency",
]

#: The table's outline is trusted when it is within this fraction of the edge's systematic
#: offset of the direct FE outline.
FE_CONTOUR_FRACTION = 0.5
#: Speeds disagreeing with p below this are a warning (the sample beads' speeds, rendered with
#: one truth, reach p ~ 0.01: the edge's shape bias differs a little between speeds).
CONSISTENCY_P_VALUE = 1e-3
#: The refractive-index change whose effect on each speed's G0 is probed (the explanation of a
#: trend).
_DN_PROBE = 0.01


def outline_distance_px(
    a_rz: np.ndarray, b_rz: np.ndarray, *, R0_um: float, pixel_size_um: float, n: float
) -> float:
    """Largest normal distance (px) of contour ``b`` from contour ``a`` on the image."""
    outline = apparent_outline(a_rz, R0_um=R0_um, pixel_size_um=pixel_size_um, refractive_index=n)
    b = np.asarray(b_rz, dtype=float)
    pts = np.column_stack([b[:, 0] * R0_um * n / pixel_size_um, b[:, 1] * R0_um / pixel_size_um])
    # (row, col) = (across, along) about the origin with a horizontal axis (theta = 0 => the
    # axis is along columns, across is minus rows; the fold makes the sign irrelevant)
    return float(np.max(np.abs(normal_distances_px(outline, pts, (0.0, 0.0), 0.0))))


def check_fe_contour(fit: OutlineFit, source, data, options) -> list[Finding]:
    """The direct FE outline at the optimum against the table's (warnings; none when DOLFINx
    is not there or ``fe_check`` is False)."""
    run = options.fe_check if options.fe_check is not None else solver.fem_available()
    if not run:
        return []
    prov = getattr(source, "provenance", {}) or {}
    law = prov.get("solved_law", prov.get("law", "neo-hookean"))
    params = dict(prov.get("law_params", {}) or {}) if law == prov.get("law") else {}
    try:
        states = solver.sweep(
            fit.beta, fit.alpha, law=law, mesh=prov.get("mesh", "default"), law_params=params
        )
    except solver.SolverConvergenceError as exc:
        message = f"the direct FE check of the contour fit did not converge: {exc}"
        return [Finding("fe_check_failed", "warning", message, (), "FE check did not converge")]
    R0_um = fit.R0_m * 1e6
    worst = max(
        outline_distance_px(
            np.asarray(source.contour(float(a), fit.beta)),
            np.asarray(s.contour_rz),
            R0_um=R0_um,
            pixel_size_um=data.pixel_size_um,
            n=data.refractive_index,
        )
        for a, s in zip(fit.alpha, states, strict=True)
    )
    if worst > FE_CONTOUR_FRACTION * data.edge_sys_px:
        message = (
            f"the model table's outline is up to {worst:.2g} px from the direct FE outline at the"
            f" optimum, not small against the edge's systematic ({data.edge_sys_px:.2g} px):"
            " the table's interpolation biases the contour fit"
        )
        return [Finding("fe_check_contour", "warning", message, (), "table outline off the FE")]
    return []


def _alone(speed: SpeedOutlines, source, inputs, data) -> tuple[float, float, float, float, float]:
    """G0, Gamma of one speed alone, their relative errors (statistical, the edge's varying
    offset at the size this speed's shape misfit shows, and that misfit: the parts that differ
    between speeds; the floor of the optics' edge offset is common to them) and the
    shift of ln G0 for a refractive index higher by :data:`_DN_PROBE`."""
    fit = fit_outlines(
        (speed,),
        source=source,
        pixel_size_um=data.pixel_size_um,
        refractive_index=data.refractive_index,
        refractive_index_err=_DN_PROBE,
        R0_m=inputs.R0_m,
        delta_rho_kg_m3=inputs.delta_rho_kg_m3,
        edge_sys_px=0.0,  # the edge's varying offset as large as this speed's misfit shows
    )
    g = np.array([1.0, 1.0 / max(fit.beta, 1e-12), 1.0])
    e = fit.sys["edge"]
    shape = MISFIT_SYS_PER_PX * float(np.nanmax(fit.misfit_px))
    err_G0 = math.hypot(math.sqrt(fit.cov[0, 0]), e[0], shape)
    err_Gamma = math.hypot(math.sqrt(g @ fit.cov @ g), g @ e, shape)
    Gamma = fit.beta * fit.G0_Pa * fit.R0_m
    return fit.G0_Pa, Gamma, err_G0, err_Gamma, float(fit.sys["refractive_index"][0])


def _chi2(values: np.ndarray, errs: np.ndarray) -> tuple[float, float]:
    w = 1.0 / errs**2
    mean = float(np.sum(w * values) / np.sum(w))
    return float(np.sum(w * (values - mean) ** 2)), mean


def speed_consistency(
    result: FitResult, speeds: tuple[SpeedOutlines, ...], source, inputs, data
) -> FitResult:
    """``result`` with each speed's own G0 and Gamma (``contour["speeds"]``), the consistency
    verdict (``contour["consistency"]``) and a warning when the speeds disagree."""
    from scipy import special  # lazy; chdtrc: chi2.sf without scipy.stats

    rows, failed = [], []
    for s in speeds:
        try:
            rows.append((s, *_alone(s, source, inputs, data)))
        except FitError as exc:
            failed.append(f"{s.label}: {exc}")
    table = [
        {
            "recording": s.label,
            "rpm": s.omega_rad_s * 30.0 / math.pi,
            "G0_Pa": G0,
            "G0_rel_err": eG,
            "Gamma_mN_m": 1e3 * Gam,
            "Gamma_rel_err": eGam,
            "dlnG0_dn": dn / _DN_PROBE,
        }
        for s, G0, Gam, eG, eGam, dn in rows
    ]
    verdict = {"n_speeds": len(rows), "failed": failed}
    warnings = []
    if len(rows) >= 2:
        lnG = np.log([r["G0_Pa"] for r in table])
        lnGam = np.log([r["Gamma_mN_m"] for r in table])
        eG = np.array([r["G0_rel_err"] for r in table])
        eGam = np.array([r["Gamma_rel_err"] for r in table])
        c2G, _ = _chi2(lnG, eG)
        c2Gam, _ = _chi2(lnGam, eGam)
        dof = len(rows) - 1
        p = float(special.chdtrc(2 * dof, c2G + c2Gam))
        verdict.update(chi2_G0=c2G, chi2_Gamma=c2Gam, dof=dof, p_value=p)
        if p < CONSISTENCY_P_VALUE:
            verdict["cause"], text = _cause(table, lnG, eG)
            message = (
                f"G0 and Gamma from each speed alone disagree beyond their errors (chi² ="
                f" {c2G + c2Gam:.3g} for {2 * dof} dof, p = {p:.2g}): {text}"
            )
            short = "speeds disagree on G0, Γ"
            warnings.append(Finding("contour_speeds_disagree", "warning", message, (), short))
    contour = {**(result.contour or {}), "speeds": table, "consistency": verdict}
    return replace(result, contour=contour, findings=(*result.findings, *warnings))


def _cause(table: list[dict], lnG: np.ndarray, eG: np.ndarray) -> tuple[str, str]:
    """The likely cause of a disagreement: a refractive-index error when one common change of
    n explains the speeds' G0, else a wrong law or a non-equilibrium."""
    omega = np.array([r["rpm"] for r in table]) * math.pi / 30.0
    s = np.array([r["dlnG0_dn"] for r in table])
    w = 1.0 / eG**2
    # ln G0_s = m + dn * s_s: weighted least squares in (m, dn)
    A = np.column_stack([np.ones_like(s), s]) * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(A, lnG * np.sqrt(w), rcond=None)
    chi2_n = float(np.sum(w * (lnG - coef[0] - coef[1] * s) ** 2))
    slope = np.polyfit(omega, lnG, 1, w=np.sqrt(w))[0]
    trend = f"G0 {'rises' if slope > 0 else 'falls'} with omega"
    if len(table) > 2 and chi2_n <= max(len(table) - 2, 1) * 2.0:
        return "refractive_index", (
            f"{trend}, as a refractive index off by {coef[1]:+.3g} would make it: check [optics]"
            " refractive_index (the outer fluid's, at the temperature)"
        )
    return "law_or_equilibrium", (
        f"{trend}: the strain-energy law may be wrong (try --law auto or a law with a"
        " parameter), or the bead was not in equilibrium at some speeds (check the steady"
        " frames)"
    )
