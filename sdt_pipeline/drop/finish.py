"""The drop kind's finish steps (:data:`sdt_pipeline.kinds.KINDS`; ``[sample] kind = "drop"``):
its checks, Γ, overlays, ``fit.json`` and report. The steps every kind shares (the tables, the
record, the status) are :mod:`sdt_pipeline.pipeline.sample`'s.

The drop's folder gets the files a drop's gets (``frames.csv``, ``measurements.csv``,
``fit.json``, ``report.html``, ``overlays/``) and one row of ``summary.csv`` (``kind`` drop,
G0 and β empty). Its Γ is the weighted mean of the per-rpm values
(:func:`sdt_pipeline.drop.fit.fit_drop`); the status follows
:mod:`sdt_pipeline.pipeline.status`: a speed left out, a flag that is not neutral, a scatter
beyond the error bars or a failed check (Γ depends on ω, no equilibrium, not a Young–Laplace
outline, the volume drifted, a wrong refractive index) make it ``fitted_with_warnings``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from sdt_pipeline import __version__, checks, flags
from sdt_pipeline.display import significant, value_error
from sdt_pipeline.drop.fit import fit_drop
from sdt_pipeline.drop.overlays import write_drop_overlays
from sdt_pipeline.drop.recording import PLATEAU_REL_TOL
from sdt_pipeline.drop.report import DropCurve, DropReport, drop_figures, render_drop_html
from sdt_pipeline.drop.result import DropFitResult
from sdt_pipeline.io import atomic_write_json, atomic_write_text
from sdt_pipeline.pipeline import bead_report, outputs
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan
from sdt_pipeline.pipeline.run import RunIdentity
from sdt_pipeline.pipeline.sample import Checked, Concluded
from sdt_pipeline.pipeline.status import (
    Issue,
    check_issues,
    issue_of,
    speed_issues,
    worth_changing,
)
from sdt_pipeline.wall_check import WALL_WARN_REL, WallEvidence, wall_evidence
from solver.drop_model import DropModel

__all__ = [
    "DROP_SOLVER",
    "check_drop_sample",
    "drop_headline",
    "drop_overlays",
    "drop_result_text",
    "drop_terminal_text",
    "fit_drop_sample",
    "report_drop",
    "write_drop_failure_report",
]

log = logging.getLogger(__name__)

#: The summary's ``solver`` of a drop.
DROP_SOLVER = "rotating drop (solver.drop)"
# Points of the model curve L/D(ω) in the report.
_CURVE_POINTS = 200


def check_drop_sample(
    drop: SamplePlan, frames: pd.DataFrame, measurements: pd.DataFrame, options: AnalyzeOptions
) -> Checked:
    """The drop's settings checked against its images (the drop kind's ``checks``)."""
    return Checked(tuple(check_issues(checks.check_drop(frames, measurements, drop.experiment))))


def fit_drop_sample(
    drop: SamplePlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    checked: Checked,
    options: AnalyzeOptions,
) -> tuple[DropFitResult, list[Issue]]:
    """The drop's Γ across speeds, the speeds' and the result's findings, the advice (the drop
    kind's ``fit``)."""
    result = _fit(drop, measurements, wall_evidence(frames, drop.experiment))
    issues = _speed_issues(measurements) + _result_issues(result)
    if result.advice:  # informative: the numbers stand, a faster spin would do better
        short = "the edge sets Γ's error at small L/D: " + result.advice.split("; ", 1)[-1]
        issues.append(Issue(result.advice, "info", short, "advice"))
    return result, issues


def drop_overlays(
    drop: SamplePlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    result: DropFitResult,
    options: AnalyzeOptions,
) -> tuple[pd.DataFrame, list[tuple[str, bytes]], list[str]]:
    """The per-speed table with ``used``, the overlay figures and what could not be drawn (the
    drop kind's ``overlays``)."""
    table = measurements.assign(used=result.points["used"].to_numpy(bool))
    overlays, warnings = write_drop_overlays(drop, frames, table, options)
    return table, overlays, warnings


def report_drop(drop: SamplePlan, done: Concluded) -> dict:
    """Write the drop's ``fit.json``, report and figures; its summary row (the drop kind's
    ``report``)."""
    result, frames, issues = done.result, done.frames, done.issues
    _write_fit_json(drop, result, frames, done.options, done.status, issues, done.run)
    row = _row(drop, result, done.measurements, frames, done.status, done.texts)
    content = _report(drop, result, done.table, frames, done.overlays, done.status, issues)
    figures = done.options.figures
    pngs = bead_report.write_figures(drop.out_dir, lambda: drop_figures(content), figures)
    atomic_write_text(drop.out_dir / "report.html", render_drop_html(content, pngs))
    return row


def drop_result_text(row: dict) -> str:
    """A fitted drop's result in words: Γ (the drop kind's ``result_text``)."""
    return outputs.gamma_text(row)


def drop_terminal_text(row: dict) -> str:
    """A fitted drop's result on its terminal line (the drop kind's ``terminal_text``)."""
    return f"{outputs.gamma_text(row)} (liquid drop)"


def drop_headline(result: DropFitResult) -> str:
    """The drop's result in a few words, for the log (the drop kind's ``headline``)."""
    return f"Gamma = {result.Gamma_mN_m:.5g} ± {result.Gamma_err_mN_m:.2g} mN/m (liquid drop)"


def _fit(drop: SamplePlan, measurements: pd.DataFrame, walls: WallEvidence | None) -> DropFitResult:
    optics, sample = drop.experiment.optics, drop.experiment.sample
    return fit_drop(
        measurements,
        wall_ratio=math.nan if walls is None else walls.ratio,
        walls_agree=walls is not None and abs(walls.ratio - 1.0) <= WALL_WARN_REL,
        delta_rho_kg_m3=sample.delta_rho_kg_m3,
        delta_rho_err_kg_m3=sample.delta_rho_err_kg_m3,
        refractive_index=optics.refractive_index,
        refractive_index_err=optics.refractive_index_err,
        pixel_size_um=optics.pixel_size_um,
        pixel_size_err_um=optics.pixel_size_err_um,
        rpm_rel_err=drop.experiment.instrument.rpm_rel_err,
        source=str(drop.out_dir / "measurements.csv"),
    )


def _speed_issues(measurements: pd.DataFrame) -> list[Issue]:
    """A speed left out (no Γ, or an excluding flag) changes the result; a flag does unless
    it is neutral (as for beads, in the same words: :func:`speed_issues`)."""
    issues = []
    for _, row in measurements.iterrows():
        _, issue = speed_issues(
            f"{row['rpm']:g} rpm ({row['recording']})",
            row["rpm"],
            row["flags"],
            measured=math.isfinite(row["Gamma_mN_m"]),
            excluded=flags.DROP_EXCLUDED_FLAGS,
            missing="no Γ",
            verb="used",
        )
        issues += [issue] if issue is not None else []
    return issues


def _result_issues(result: DropFitResult) -> list[Issue]:
    """The result's own warnings all change what Γ is worth."""
    return [issue_of(f, "fit") for f in result.findings]


def _frame_methods(frames: pd.DataFrame) -> dict[str, int]:
    """How many plateau frames each per-frame method gave (Young–Laplace, corrected Vonnegut)."""
    if "method" not in frames.columns:
        return {}
    used = frames[frames["steady"].astype(bool)]
    counts = used["method"].dropna().astype(str).value_counts()
    return {str(k): int(v) for k, v in sorted(counts.items())}


def _method_label(frames: pd.DataFrame) -> str:
    """The per-frame method(s), joined by ``+`` (``young-laplace``...)."""
    return "+".join(_frame_methods(frames)) or "unknown"


def _drop_radius_um(result: DropFitResult, measurements: pd.DataFrame) -> float:
    """Median volume-equivalent radius over the speeds used."""
    used = measurements["R0_um"].to_numpy(float)[result.points["used"].to_numpy(bool)]
    used = used[np.isfinite(used)]
    return float(np.median(used)) if used.size else math.nan


def _row(
    drop: SamplePlan,
    result: DropFitResult,
    measurements: pd.DataFrame,
    frames: pd.DataFrame,
    status: str,
    texts: Sequence[str],
) -> dict:
    """The summary row of a drop (``SUMMARY_COLUMNS``; G0 and β empty)."""
    row = dict.fromkeys(outputs.SUMMARY_COLUMNS, math.nan)
    row.pop("run_id", None)
    row.update(
        bead=drop.name,
        kind="drop",
        status=status,
        Gamma_mN_m=result.Gamma_mN_m,
        Gamma_err_mN_m=result.Gamma_err_mN_m,
        R0_um=_drop_radius_um(result, measurements),
        n_rpm=result.n_used,
        method=_method_label(frames),
        solver=DROP_SOLVER,
        message="; ".join(texts),
    )
    return row


def _inputs(drop: SamplePlan, frames: pd.DataFrame) -> dict:
    settings = dataclasses.asdict(drop.experiment)
    settings["sources"] = [str(p) for p in drop.experiment.sources]
    times = {}
    for name, grp in frames.groupby("recording", sort=False):
        t = grp["time_s"].to_numpy(float)
        start = grp["start_s"].to_numpy(float) if "start_s" in grp.columns else t * math.nan
        times[str(name)] = {
            "frame_interval_s": float(np.median(np.diff(t))) if t.size > 1 else math.nan,
            "start_s": float(start[0]) if start.size else math.nan,
            "equilibrated": bool(grp["equilibrated"].iloc[0]),
        }
    return {
        "drop_dir": str(drop.bead_dir),
        "recordings": [
            {"name": r.name, "path": str(r.path), "rpm": float(r.rpm), **times.get(r.name, {})}
            for r in drop.recordings
        ],
        "experiment": settings,
        "frame_methods": _frame_methods(frames),
        "plateau_rel_tol": PLATEAU_REL_TOL,
    }


def _write_fit_json(
    drop: SamplePlan,
    result: DropFitResult,
    frames: pd.DataFrame,
    options: AnalyzeOptions,
    status: str,
    issues: Sequence[Issue],
    run: RunIdentity,
) -> None:
    document = {
        **result.to_dict(),
        "method": _method_label(frames),
        "bead": drop.name,
        "inputs": _inputs(drop, frames),
        "settings": {"overlays": options.overlays},
        "version": __version__,
        "solver": {"model": DROP_SOLVER},
        "status": status,
        "sample_warnings": [i.to_dict() for i in issues],
        # the 0.1 name, kept for one release (CHANGELOG)
        "bead_warnings": [i.to_dict() for i in issues],
        "run": run.to_dict(),
    }
    atomic_write_json(drop.out_dir / "fit.json", document)


def _curve(result: DropFitResult, measurements: pd.DataFrame, drop: SamplePlan) -> DropCurve | None:
    """L/D(ω) of the rotating-drop model at the drop's Γ and median volume."""
    radius = _drop_radius_um(result, measurements)
    if not (math.isfinite(radius) and result.Gamma_N_m > 0):
        return None
    model = DropModel(result.Gamma_N_m, drop.experiment.sample.delta_rho_kg_m3, 1e-6 * radius)
    omega = measurements["omega_rad_s"].to_numpy(float)
    span = np.ptp(omega) if omega.size > 1 else 0.5 * omega.max()
    grid = np.linspace(
        max(omega.min() - 0.05 * span, 1.0), omega.max() + 0.05 * span, _CURVE_POINTS
    )
    try:
        ratio = model.aspect_ratio(grid)
    except ValueError:  # beyond the model's range (L/D > ~350)
        return None
    label = f"rotating drop at Γ = {result.Gamma_mN_m:.4g} mN/m, a = {radius:.0f} µm"
    return DropCurve(grid, ratio, label)


def _details(
    drop: SamplePlan, result: DropFitResult, frames: pd.DataFrame
) -> list[tuple[str, str]]:
    optics, sample = drop.experiment.optics, drop.experiment.sample
    m = result.mean
    methods = ", ".join(f"{k}: {v} frames" for k, v in _frame_methods(frames).items())
    rho_err = f"± {sample.rho_err_kg_m3:g} each" if sample.rho_err_kg_m3 > 0 else "errors not given"
    pixel = value_error(optics.pixel_size_um, optics.pixel_size_err_um, "µm/px")
    index = value_error(optics.refractive_index, optics.refractive_index_err)
    return [
        ("Γ errors", f"statistical {significant(1e3 * result.Gamma_stat_err_N_m)} mN/m "
         f"(Birge scale {m.scale:.3g}), "
         f"systematic {significant(1e3 * result.Gamma_sys_err_N_m)} mN/m"),
        ("systematic parts", result.systematic_text()),
        ("rpm accuracy", f"{100 * drop.experiment.instrument.rpm_rel_err:g} % ([instrument] "
         "rpm_rel_err)"),
        ("χ²/dof", f"{m.chi2:.3g} / {m.dof} (p = {m.p_value:.2g})"),
        ("speeds used", f"{result.n_used} of {result.n_points}"),
        ("per-frame method", methods or "–"),
        ("ρ drop, ρ fluid", f"{sample.rho_drop_kg_m3:g}, {sample.rho_fluid_kg_m3:g} kg/m³ "
         f"({rho_err})"),
        ("optics", f"pixel size {pixel}, refractive index {index}, "
         f"{optics.imaging}, axis {optics.axis}"),
        ("frame rate", f"{optics.fps:g} fps ([optics] fps)" if optics.fps else "from each video"),
        ("settings", ", ".join(str(p) for p in drop.experiment.sources)),
        ("sdt-pipeline", __version__),
    ]  # fmt: skip


def _report(
    drop: SamplePlan,
    result: DropFitResult,
    table: pd.DataFrame,
    frames: pd.DataFrame,
    overlays: Sequence[tuple[str, bytes]],
    status: str,
    issues: Sequence[Issue],
) -> DropReport:
    return DropReport(
        name=drop.name,
        status=status,
        status_notes=tuple(i.terminal for i in worth_changing(issues)),
        headline=(
            ("Γ", value_error(result.Gamma_mN_m, result.Gamma_err_mN_m, "mN/m")),
            ("speeds", f"{result.n_used} of {result.n_points} used"),
        ),
        details=tuple(_details(drop, result, frames)),
        warnings=tuple(i.text for i in issues if i.severity != "info"),
        notes=tuple(i.text for i in issues if i.severity == "info"),
        checks=tuple((c.name, c.status, c.text) for c in result.checks),
        measurements=table,
        frames=frames,
        Gamma_mN_m=result.Gamma_mN_m,
        Gamma_stat_err_mN_m=1e3 * result.Gamma_stat_err_N_m,
        curve=_curve(result, table, drop),
        overlays=tuple(overlays),
        fit_text=result.report(),
    )


def write_drop_failure_report(
    drop: SamplePlan,
    message: str,
    issues: Sequence[Issue],
    measurements: pd.DataFrame | None,
    frames: pd.DataFrame | None,
    status: str,
) -> None:
    """The report of a drop that failed or had nothing to analyse: why, its warnings, what was
    measured (the drop kind's ``failure_report``)."""
    page = render_drop_html(
        DropReport(
            name=drop.name,
            status=status,
            headline=(("error" if status == "failed" else "skipped", message),),
            warnings=tuple(i.text for i in issues if i.severity != "info"),
            notes=tuple(i.text for i in issues if i.severity == "info"),
            measurements=measurements,
            frames=frames,
        )
    )
    atomic_write_text(drop.out_dir / "report.html", page)
