"""A liquid drop's interfacial tension Γ from its per-rpm values: weighted mean, honest errors.

Each rotation speed gives one Γ (the median over the frames of its plateau, with the standard
error of that median; :mod:`sdt_pipeline.drop.aggregate`). A liquid drop at equilibrium
has one Γ, so the drop's value is their weighted mean (:func:`weighted_mean`), and the test that
the points agree — no trend with ω, no scatter beyond the bars — is part of the result
(:mod:`~sdt_pipeline.drop.checks`).

Errors, 1 sigma:

*Statistical*: ``1 / sqrt(Σ w_i)``, ``w_i = 1/σ_i²``, times the Birge ratio
``R = sqrt(χ²/(N − 1))`` when ``R > 1``: the mean of repeated measurements of one constant, so
a scatter beyond the bars is direct evidence that the bars are too small (the Particle Data
Group's rule for averages; a bead's fit, with a model between data and result, inflates only
when χ² is improbable). Without usable bars the scatter sets the error (``std / sqrt(N)``).

*Systematic* (common to every speed, so they do not average out; added in quadrature):
Γ ∝ Δρ ω² × length³ at fixed L/D, hence ``δΓ/Γ = δΔρ/Δρ`` (density difference),
``2 δω/ω`` (the rpm scale, :data:`~sdt_pipeline.fit.RPM_RELATIVE_ACCURACY`), ``3 δp/p``
(pixel size: every length), and ``|s̄| δn/n`` for the refractive index, which divides only the
across-axis lengths: ``s = d ln Γ / d ln n = −3 + d ln f / d ln(L/D)``
(:func:`~sdt_pipeline.drop.index_error.index_sensitivity`), averaged with the weights.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.drop.advice import small_deformation_advice
from sdt_pipeline.drop.checks import (
    Check,
    DropEvidence,
    drop_checks,
    shape_consistency,
    trend_test,
)
from sdt_pipeline.drop.index_error import (
    index_sensitivity,
    refractive_index_hypothesis,
)
from sdt_pipeline.drop.mean import edge_split
from sdt_pipeline.drop.result import DropFitResult, SystematicPart
from sdt_pipeline.drop.stats import WeightedMean, weighted_mean
from sdt_pipeline.errors import FitError, InputTableError
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.uncertainty import CHI2_P_VALUE_WARNING
from sdt_pipeline.physics import RPM_RELATIVE_ACCURACY

__all__ = ["WeightedMean", "fit_drop", "weighted_mean"]

#: Columns :func:`fit_drop` needs in the per-rpm table.
_REQUIRED = ("recording", "rpm", "omega_rad_s", "aspect_ratio", "Gamma_mN_m", "Gamma_err_mN_m")


def _rel(err: float, value: float, name: str) -> float:
    if not (math.isfinite(err) and err >= 0):
        raise InputTableError(f"{name} must be a non-negative number, got {err!r}")
    return err / value


def _systematics(
    points: pd.DataFrame,
    w_gamma: np.ndarray,
    *,
    delta_rho_kg_m3: float,
    delta_rho_err_kg_m3: float,
    refractive_index: float,
    refractive_index_err: float,
    pixel_size_um: float,
    pixel_size_err_um: float,
    rpm_rel_err: float,
) -> tuple[SystematicPart, ...]:
    """The four systematic parts; the index sensitivity averaged with the mean's weights × Γ."""
    s = index_sensitivity(points["aspect_ratio"].to_numpy(float))
    s_mean = float(np.sum(w_gamma * s) / np.sum(w_gamma)) if np.all(np.isfinite(s)) else -3.0
    parts = (
        ("delta_rho", _rel(delta_rho_err_kg_m3, delta_rho_kg_m3, "delta_rho_err_kg_m3"), 1.0),
        ("rpm", _rel(rpm_rel_err, 1.0, "rpm_rel_err"), 2.0),
        ("pixel_size", _rel(pixel_size_err_um, pixel_size_um, "pixel_size_err_um"), 3.0),
        (
            "refractive_index",
            _rel(refractive_index_err, refractive_index, "refractive_index_err"),
            s_mean,
        ),
    )
    return tuple(SystematicPart(name, r, k, abs(k) * r) for name, r, k in parts)


def _used_rows(table: pd.DataFrame, excluded: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """Which speeds enter the mean, and a warning per speed left out or flagged."""
    gamma = table["Gamma_mN_m"].to_numpy(float)
    used = np.isfinite(gamma) & (gamma > 0)
    warnings = []
    for i, row in table.iterrows():
        label = f"{row['rpm']:g} rpm ({row['recording']})"
        words = flags.split(row.get("flags", ""))
        out = sorted(set(words) & set(excluded))
        if not used[i]:
            warnings.append(f"{label}: no Γ measured, not used")
        elif out:
            used[i] = False
            warnings.append(f"{label}: not used ({', '.join(out)})")
        elif worrying := [f for f in words if f not in flags.INFORMATIVE_FLAGS]:
            warnings.append(f"{label}: flagged {', '.join(worrying)}")
    return used, warnings


def _evidence(
    points: pd.DataFrame,
    table: pd.DataFrame,
    mean: WeightedMean,
    refractive_index: float,
    walls: tuple[float, bool],
) -> DropEvidence:
    """The tests of :mod:`~sdt_pipeline.drop.checks` on the used points."""
    use = points[points["used"]]
    g, e = use["Gamma_mN_m"].to_numpy(float), use["Gamma_err_mN_m"].to_numpy(float)
    x = use["aspect_ratio"].to_numpy(float)
    omega_trend = trend_test(use["omega_rad_s"], g, e, variable="omega_rad_s")
    time_trend, corr = None, math.nan
    if "time_s" in use.columns and np.all(np.isfinite(use["time_s"].to_numpy(float))):
        t = use["time_s"].to_numpy(float)
        time_trend = trend_test(t, g, e, variable="time_s")
        if len(t) >= 3 and np.ptp(t) > 0 and np.ptp(use["omega_rad_s"]) > 0:
            corr = float(np.corrcoef(use["omega_rad_s"].to_numpy(float), t)[0, 1])
    shape_rel = np.full(len(use), math.nan)
    if "Gamma_vonnegut_corrected_mN_m" in use.columns:
        shape_rel = shape_consistency(g, use["Gamma_vonnegut_corrected_mN_m"].to_numpy(float))
    r0 = use["R0_um"].to_numpy(float) if "R0_um" in use.columns else np.array([])
    r0 = r0[np.isfinite(r0)]
    spread = float(np.ptp(r0) / np.median(r0)) if r0.size >= 2 else math.nan
    not_eq = tuple(
        str(r["recording"])
        for _, r in table.iterrows()
        if "not_equilibrated" in flags.split(r.get("flags", ""))
    )
    index = refractive_index_hypothesis(x, g, e, refractive_index=refractive_index)
    return DropEvidence(
        omega_trend=omega_trend,
        constancy_p=mean.p_value,
        time_trend=time_trend,
        omega_time_correlation=corr,
        index=index,
        shape_rel=shape_rel,
        aspect_ratio=x,
        volume_spread_rel=spread,
        not_equilibrated=not_eq,
        refractive_index=refractive_index,
        wall_ratio=walls[0],
        walls_agree=walls[1],
        edge_rel=(use["Gamma_edge_err_mN_m"] / use["Gamma_mN_m"]).to_numpy(float)
        if "Gamma_edge_err_mN_m" in use.columns
        else np.empty(0),
    )


def _combine(
    table: pd.DataFrame, used: np.ndarray
) -> tuple[pd.DataFrame, WeightedMean, np.ndarray]:
    """The per-speed points (with ``used`` and the normalised residuals), their weighted mean,
    and each used point's weight in it times its Γ (for averaging sensitivities over Γ)."""
    extra = ("Gamma_stat_err_mN_m", "Gamma_edge_err_mN_m", "Gamma_vonnegut_mN_m",
             "Gamma_vonnegut_corrected_mN_m", "time_s", "R0_um")  # fmt: skip
    points = table[[*_REQUIRED, *(c for c in extra if c in table.columns)]].copy()
    points["used"] = used
    g = points.loc[used, "Gamma_mN_m"].to_numpy(float)
    e = points.loc[used, "Gamma_err_mN_m"].to_numpy(float)
    mean = weighted_mean(g, e)
    points["normalized_residual"] = (points["Gamma_mN_m"] - mean.mean) / (
        points["Gamma_err_mN_m"] * mean.scale
    )
    w = 1.0 / e**2 if mean.weighted else np.ones_like(g)
    return points, mean, w * g


def fit_drop(
    measurements: pd.DataFrame,
    *,
    delta_rho_kg_m3: float,
    refractive_index: float,
    pixel_size_um: float,
    delta_rho_err_kg_m3: float = 0.0,
    refractive_index_err: float = 0.0,
    pixel_size_err_um: float = 0.0,
    rpm_rel_err: float = RPM_RELATIVE_ACCURACY,
    excluded_flags: Sequence[str] = flags.DROP_EXCLUDED_FLAGS,
    source: str = "measurements",
    wall_ratio: float = math.nan,
    walls_agree: bool = False,
) -> DropFitResult:
    """The drop's Γ from its per-rpm table: weighted mean, errors, checks.

    Parameters
    ----------
    measurements : DataFrame
        One row per speed (:data:`sdt_pipeline.drop.aggregate.DROP_RPM_COLUMNS`):
        needs ``recording, rpm, omega_rad_s, aspect_ratio, Gamma_mN_m, Gamma_err_mN_m``; uses
        ``flags``, ``time_s``, ``R0_um``, ``Gamma_vonnegut_mN_m`` and
        ``Gamma_vonnegut_corrected_mN_m`` when present.
    delta_rho_kg_m3 : float, keyword-only
        ``rho_fluid − rho_drop`` (> 0).
    refractive_index, pixel_size_um : float, keyword-only
        As used by the measurement (for the systematic errors and the index check).
    delta_rho_err_kg_m3, refractive_index_err, pixel_size_err_um : float, keyword-only
        1-sigma errors of those inputs (default 0: not propagated).
    rpm_rel_err : float, keyword-only
        Relative accuracy of the rotation rate (a common scale error; default 1 %).
    excluded_flags : sequence of str, keyword-only
        Speeds with one of these flags are left out of the mean (reported).
    source : str, keyword-only
        Name of the table in messages.
    wall_ratio, walls_agree : float, bool, keyword-only
        The walls against ``n D / pixel_size_um`` (:class:`~.checks.DropEvidence`).

    Returns
    -------
    DropFitResult

    Raises
    ------
    InputTableError
        Missing columns or bad error inputs.
    FitError
        No speed with a usable Γ.
    """
    missing = [c for c in _REQUIRED if c not in measurements.columns]
    if missing:
        raise InputTableError(f"{source}: missing columns {missing}")
    if not (math.isfinite(delta_rho_kg_m3) and delta_rho_kg_m3 > 0):
        raise InputTableError(
            f"{source}: delta_rho_kg_m3 = rho_fluid - rho_drop must be > 0, got "
            f"{delta_rho_kg_m3!r} (a drop must be lighter than the outer fluid)"
        )
    table = measurements.reset_index(drop=True)
    used, speed_warnings = _used_rows(table, excluded_flags)
    if not used.any():
        raise FitError(_nothing_to_combine(table, speed_warnings, excluded_flags))
    points, mean, weights = _combine(table, used)
    systematic = _systematics(
        points[used],
        weights,
        delta_rho_kg_m3=delta_rho_kg_m3,
        delta_rho_err_kg_m3=delta_rho_err_kg_m3,
        refractive_index=refractive_index,
        refractive_index_err=refractive_index_err,
        pixel_size_um=pixel_size_um,
        pixel_size_err_um=pixel_size_err_um,
        rpm_rel_err=rpm_rel_err,
    )
    stat_mN_m, edge = edge_split(points[points["used"]], mean)
    if edge is not None:
        systematic = (*systematic, SystematicPart("edge", edge, 1.0, edge))
    evidence = _evidence(points, table, mean, refractive_index, (wall_ratio, walls_agree))
    checks = drop_checks(evidence)
    gamma = 1e-3 * mean.mean
    stat = 1e-3 * stat_mN_m
    sys = gamma * math.sqrt(sum(s.rel_err**2 for s in systematic))
    return DropFitResult(
        Gamma_N_m=gamma,
        Gamma_err_N_m=math.hypot(stat, sys) if math.isfinite(stat) else sys,
        Gamma_stat_err_N_m=stat,
        Gamma_sys_err_N_m=sys,
        mean=mean,
        systematic=systematic,
        omega_trend=evidence.omega_trend,
        time_trend=evidence.time_trend,
        index=evidence.index,
        checks=checks,
        points=points.drop(columns=[c for c in ("R0_um",) if c in points.columns]),
        speed_warnings=tuple(speed_warnings),
        findings=tuple(_fit_warnings(mean, checks)),
        advice=small_deformation_advice(
            table[used], Gamma_N_m=gamma, delta_rho_kg_m3=delta_rho_kg_m3
        ),
    )


def _nothing_to_combine(
    table: pd.DataFrame, speed_warnings: Sequence[str], excluded: Sequence[str]
) -> str:
    """Why no speed gives the drop's Γ, speed by speed, and what the flags that left them out
    mean (the user's next step: record until Γ is steady, for a relaxing drop)."""
    words = {w for cell in table.get("flags", pd.Series(dtype=str)) for w in flags.split(cell)}
    meanings = [f"{w}: {flags.RPM_FLAGS[w]}" for w in sorted(words & set(excluded))
                if w in flags.RPM_FLAGS]  # fmt: skip
    advice = (
        "; record each speed until Γ is steady (a longer recording, or a longer wait after "
        "each speed change)"
        if "not_equilibrated" in words
        else ""
    )
    why = "; ".join([*speed_warnings, *meanings])
    return f"no speed with a Γ at equilibrium to combine ({why}){advice}"


def _fit_warnings(mean: WeightedMean, checks: Sequence[Check]) -> list[Finding]:
    """The result's own warnings: scatter beyond the bars, one speed only, failed checks."""
    out = []
    if mean.weighted and mean.dof > 0 and mean.p_value < CHI2_P_VALUE_WARNING:
        message = (
            f"the per-rpm Γ scatter beyond their error bars (χ²/dof = {mean.chi2:.3g}/"
            f"{mean.dof}, p = {mean.p_value:.2g}): statistical error scaled by the Birge ratio "
            f"{mean.scale:.3g}"
        )
        out.append(Finding("gamma_scatter", "warning", message, (), message.split(":")[0]))
    if mean.dof == 0:
        message = "one speed only: Γ cannot be tested for independence of ω"
        out.append(Finding("one_speed", "warning", message, (), "one speed only"))
    if not mean.weighted:
        message = "per-rpm errors missing: equal weights, the scatter sets the error"
        out.append(Finding("equal_weights", "warning", message, (), "per-rpm errors missing"))
    out += [
        Finding(f"check:{c.name}", "warning", f"{c.name}: {c.text}", (), c.name)
        for c in checks
        if c.status == "warning"
    ]
    return out
