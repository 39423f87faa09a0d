"""One bead, from its cached frame tables to its results: aggregate, choose the speeds to fit,
fit G0 and Γ, write every file; or reuse the results of an earlier run when nothing they depend
on changed (:func:`finish_bead_cached`)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.errors import SDTError
from sdt_pipeline.fit import FitResult, fit_measurements
from sdt_pipeline.measure import ASPECT_RATIO_REL_ACCURACY, BeadR0, aggregate_recordings, bead_R0
from sdt_pipeline.pipeline import outputs
from sdt_pipeline.pipeline.cache import (
    BeadAnalyses,
    bead_key,
    bead_record_path,
    read_bead_record,
    write_bead_record,
)
from sdt_pipeline.pipeline.plan import AnalyzeOptions, BeadPlan
from solver import SolverConvergenceError

__all__ = ["BeadOutcome", "finish_bead", "finish_bead_cached", "rows_to_fit"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BeadOutcome:
    """The result of one bead: ``status`` is ``"fitted"`` or ``"failed"``.

    ``row`` is its summary row (``SUMMARY_COLUMNS``), ``warnings`` what the report lists.
    """

    name: str
    status: str
    message: str
    row: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


def finish_bead_cached(
    bead: BeadPlan, analyses: BeadAnalyses, options: AnalyzeOptions
) -> BeadOutcome:
    """:func:`finish_bead`, or its recorded outcome when nothing it depends on changed.

    A fitted bead's outcome is recorded last (``.cache/bead.<key>.json``), after all its files:
    if a run is interrupted before, the next run redoes the bead.
    """
    if bead.error is not None:
        return finish_bead(bead, analyses, options)
    marker = bead_record_path(bead.out_dir, bead_key(bead, analyses, options))
    record = None if options.force else read_bead_record(bead.out_dir, marker)
    if record is not None:
        log.info("%s: results up to date, fit reused (%s)", bead.name, marker.name)
        row, warnings = record
        return BeadOutcome(bead.name, "fitted", row["message"], row, warnings)
    outcome = finish_bead(bead, analyses, options)
    if outcome.status == "fitted":
        write_bead_record(bead.out_dir, marker, outcome.row, outcome.warnings)
    return outcome


def finish_bead(bead: BeadPlan, analyses: BeadAnalyses, options: AnalyzeOptions) -> BeadOutcome:
    """Aggregate, fit, draw and write everything of one bead."""
    if bead.error is not None:
        return _failed(bead, bead.error, bead.problems)
    warnings = [*bead.problems] + [
        f"skipped {name}: {why}" for name, why in analyses.skipped.items()
    ]
    tables = [
        outputs.read_table(analyses.cache_files[r.name])
        for r in bead.recordings
        if r.name not in analyses.skipped
    ]
    if not tables:
        return _failed(bead, "no recording could be analysed", warnings)
    frames = pd.concat(tables, ignore_index=True)
    outputs.write_csv(bead.out_dir / "frames.csv", frames)
    try:
        measurements = aggregate_recordings(frames, experiment=bead.experiment)
    except SDTError as exc:
        return _failed(bead, str(exc), warnings)
    outputs.write_csv(bead.out_dir / "measurements.csv", measurements)
    # the fit reads the table as written, as sdt-fit would
    measurements = outputs.read_table(bead.out_dir / "measurements.csv")
    return _fit_and_report(bead, frames, measurements, warnings, options)


def _failed(
    bead: BeadPlan,
    message: str,
    warnings: Sequence[str] = (),
    measurements: pd.DataFrame | None = None,
) -> BeadOutcome:
    """Log a bead's failure and write its failure report."""
    log.error("%s: failed: %s", bead.name, message)
    row = outputs.failed_row(bead.name, message, warnings)
    outcome = BeadOutcome(bead.name, "failed", message, row, tuple(warnings))
    outputs.write_failure_report(bead, message, outcome.warnings, measurements)
    return outcome


def rows_to_fit(measurements: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """The rotation speeds the fit uses, and a warning per speed left out or flagged.

    Speeds without a measured aspect ratio and those carrying an excluding flag
    (:data:`sdt_pipeline.flags.EXCLUDED_FLAGS`) are left out; other flags, but the
    informative ones, are only reported.
    """
    warnings = []
    keep = np.isfinite(measurements["aspect_ratio"].to_numpy(float))
    for i, row in measurements.iterrows():
        words = flags.split(row["flags"])
        excluded = flags.excluded(row["flags"])
        label = f"{row['rpm']:g} rpm ({row.get('recording', '')})"
        if not keep[i]:
            warnings.append(f"{label}: no steady frame measured, not fitted")
        elif excluded:
            keep[i] = False
            warnings.append(f"{label}: not fitted ({', '.join(excluded)})")
        elif worrying := [f for f in words if f not in flags.INFORMATIVE_FLAGS]:
            warnings.append(f"{label}: flagged {', '.join(worrying)}")
    return measurements[keep].reset_index(drop=True), warnings


def _bead_radius(bead: BeadPlan, measurements: pd.DataFrame) -> tuple[BeadR0, str]:
    """The bead's R0 for the fit and a phrase saying where the radius comes from."""
    r0 = bead_R0(measurements, experiment=bead.experiment)
    source = {
        "config": "experiment.toml",
        "volume": f"median volume-equivalent radius over {r0.n_rpm} rpm",
    }.get(r0.source, r0.source)
    return r0, source


def _fit(bead: BeadPlan, to_fit: pd.DataFrame, r0: BeadR0, options: AnalyzeOptions) -> FitResult:
    """G0 and Γ of the bead from the speeds ``to_fit`` (as ``sdt-fit measurements.csv``)."""
    sample = bead.experiment.sample
    return fit_measurements(
        to_fit,
        R0_um=r0.R0_um,
        R0_err_um=r0.R0_err_um,
        rho_bead_kg_m3=sample.rho_bead_kg_m3,
        rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
        method=options.method,
        aspect_ratio_rel_sys=ASPECT_RATIO_REL_ACCURACY,
        # None: the fit runs its direct DOLFINx check when DOLFINx is there.
        fe_check=None if options.use_fem else False,
        source=str(bead.out_dir / "measurements.csv"),
    )


def _fit_and_report(
    bead: BeadPlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    warnings: list[str],
    options: AnalyzeOptions,
) -> BeadOutcome:
    """Fit G0 and Gamma, then write fit.json, the overlays and report.html of one bead."""
    to_fit, row_warnings = rows_to_fit(measurements)
    warnings = [*warnings, *row_warnings]
    try:
        r0, R0_source = _bead_radius(bead, measurements)
        result = _fit(bead, to_fit, r0, options)
    except (SDTError, SolverConvergenceError) as exc:
        return _failed(bead, str(exc), warnings, measurements)
    all_warnings = [*warnings, *result.warnings]
    info = outputs.solver_info(result, options)
    outputs.write_fit_json(bead, result, r0, R0_source, warnings, options, info)
    table = measurements.copy()
    table["used_in_fit"] = outputs.used_in_fit(measurements, result)
    overlays, overlay_warnings = outputs.write_overlays(bead, frames, table, result, options)
    all_warnings += overlay_warnings
    row = outputs.fitted_row(bead.name, result, r0.R0_um, info, all_warnings)
    outputs.write_report(bead, table, result, overlays, all_warnings, r0, R0_source, info)
    log.info(
        "%s: G0 = %.4g ± %.2g Pa, Gamma = %.4g ± %.2g mN/m",
        bead.name,
        result.G0_Pa,
        result.G0_err_Pa,
        result.Gamma_mN_m,
        result.Gamma_err_mN_m,
    )
    return BeadOutcome(bead.name, "fitted", row["message"], row, tuple(all_warnings))
