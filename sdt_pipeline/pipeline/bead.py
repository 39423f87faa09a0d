"""One bead, from its cached frame tables to its results: aggregate, choose the speeds to fit,
check the settings against the images, fit G0 and Γ, write every file; or reuse the results of
an earlier run when nothing they depend on changed (:func:`finish_bead_cached`).

A bead's status and warnings follow :mod:`sdt_pipeline.pipeline.status`. Any error reading or
writing one bead's files (permissions, a full disk) fails that bead, not the run.
"""

from __future__ import annotations

import logging
import warnings as pywarnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from sdt_pipeline import checks
from sdt_pipeline.errors import SDTError
from sdt_pipeline.fit import DEFAULT_METHOD, METHODS, FitResult, fit_measurements
from sdt_pipeline.measure import ASPECT_RATIO_REL_ACCURACY, BeadR0, aggregate_recordings, bead_R0
from sdt_pipeline.measure.run_segments import add_run_columns, run_notes
from sdt_pipeline.pipeline import bead_report, contour, outputs, overlay_files
from sdt_pipeline.pipeline.cache import (
    BeadAnalyses,
    bead_key,
    bead_record_path,
    forget_bead_records,
    read_bead_record,
    write_bead_record,
)
from sdt_pipeline.pipeline.plan import AnalyzeOptions, BeadPlan, bead_law_options
from sdt_pipeline.pipeline.run import RunIdentity
from sdt_pipeline.pipeline.status import (
    LEFT_OUT,
    Issue,
    check_issues,
    fit_issues,
    plan_issues,
    speed_issues,
    status_of,
    worth_changing,
)
from sdt_pipeline.speed_check import check_speeds
from solver import SolverConvergenceError

__all__ = [
    "BeadOutcome",
    "finish_bead",
    "finish_bead_cached",
    "speeds_to_fit",
    "unexpected_failure",
]

log = logging.getLogger(__name__)
# The fitted statuses (a bead record is kept for them).
FITTED = ("fitted", "fitted_with_warnings")


@dataclass(frozen=True)
class BeadOutcome:
    """The result of one bead: ``status`` is one of :data:`~sdt_pipeline.pipeline.status.STATUSES`.

    ``row`` is its summary row (``SUMMARY_COLUMNS`` but ``run_id``), ``warnings`` the texts the
    report lists, ``issues`` the same with their severity, ``library_warnings`` the Python
    warnings raised while fitting and drawing (for the run's log, not stored).
    """

    name: str
    status: str
    message: str
    row: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    issues: tuple[Issue, ...] = ()
    library_warnings: tuple[str, ...] = ()

    @property
    def worth_changing(self) -> tuple[Issue, ...]:
        """The issues that change what the numbers are worth."""
        return tuple(worth_changing(self.issues))

    @property
    def recordings_skipped(self) -> int:
        """How many of the bead's recordings were skipped (unreadable, no rpm...)."""
        return sum(i.kind == "recording_skipped" for i in self.issues)

    @property
    def unmatched_entries(self) -> tuple[str, ...]:
        """The bead's settings entries that match no recording, in a few words each."""
        return tuple(i.terminal for i in self.issues if i.kind == "setting_unmatched")


def finish_bead_cached(
    bead: BeadPlan, analyses: BeadAnalyses, options: AnalyzeOptions, run: RunIdentity
) -> BeadOutcome:
    """:func:`finish_bead`, or its recorded outcome when nothing it depends on changed.

    A fitted bead's outcome is recorded last (``.cache/bead.<key>.json``), after all its files,
    and every older record is removed before the first of them is written: if a run is
    interrupted in between, or the bead fails, the next run redoes the bead. An ``OSError`` on
    the bead's files fails the bead with one line naming the file.
    """
    try:
        if bead.error is not None or analyses.write_error is not None:
            forget_bead_records(bead.out_dir)
            return finish_bead(bead, analyses, options, run)
        marker = bead_record_path(bead.out_dir, bead_key(bead, analyses, options))
        record = None if options.force else read_bead_record(bead.out_dir, marker)
        if record is not None:
            log.info("%s: results up to date, fit reused (%s)", bead.name, marker.name)
            return _reused(bead, record, run)
        forget_bead_records(bead.out_dir)
        outcome = finish_bead(bead, analyses, options, run)
        if outcome.status in FITTED:
            issues = [i.to_dict() for i in outcome.issues]
            write_bead_record(bead.out_dir, marker, outcome.row, issues)
        return outcome
    except OSError as exc:
        return _failed(bead, outputs.os_error_message(exc))


def _reused(bead: BeadPlan, record: tuple[dict, tuple[dict, ...]], run: RunIdentity) -> BeadOutcome:
    """The recorded outcome of a bead, its ``fit.json`` stamped with this run."""
    row, issue_dicts = record
    issues = tuple(Issue.from_dict(d) for d in issue_dicts)
    outputs.stamp_fit_json(bead.out_dir, run)
    return BeadOutcome(
        bead.name, row["status"], row["message"], row, tuple(i.text for i in issues), issues
    )


def finish_bead(
    bead: BeadPlan, analyses: BeadAnalyses, options: AnalyzeOptions, run: RunIdentity
) -> BeadOutcome:
    """Aggregate, check, fit, draw and write everything of one bead."""
    if bead.skip_reason is not None:
        return _skipped(bead, bead.skip_reason)
    if bead.error is not None:
        return _failed(bead, bead.error, _plan_issues(bead))
    if analyses.write_error is not None:
        return _failed(bead, analyses.write_error, _plan_issues(bead))
    issues = _plan_issues(bead) + outputs.skipped_issues(analyses)
    frames = outputs.write_frames(bead, analyses)
    if frames is None:
        return _failed(bead, "no recording could be analysed", issues)
    try:
        measurements = aggregate_recordings(frames, experiment=bead.experiment)
    except SDTError as exc:
        return _failed(bead, str(exc), issues, written=("frames.csv",))
    measurements = add_run_columns(measurements, frames, bead.recordings, bead.experiment)
    issues += [Issue(t, sev, short, "run") for sev, t, short in run_notes(measurements, frames)]
    measurements = outputs.write_measurements(bead, measurements)
    with pywarnings.catch_warnings(record=True) as caught:
        outcome = _fit_and_report(bead, frames, measurements, issues, options, run)
    library = tuple(f"{bead.name}: {w.category.__name__}: {w.message}" for w in caught)
    return outcome if not library else _with_library_warnings(outcome, library)


def _with_library_warnings(outcome: BeadOutcome, library: tuple[str, ...]) -> BeadOutcome:
    return BeadOutcome(
        outcome.name,
        outcome.status,
        outcome.message,
        outcome.row,
        outcome.warnings,
        outcome.issues,
        library,
    )


def _plan_issues(bead: BeadPlan) -> list[Issue]:
    """The recordings left out while listing them (no rpm...)."""
    return plan_issues(bead.problems, bead.unmatched)


def unexpected_failure(bead: BeadPlan, exc: Exception) -> BeadOutcome:
    """A sample (bead or drop) whose finish raised what no check foresaw (a bug): it fails,
    saying so, with the traceback in the run's log; the other samples go on."""
    log.debug("%s: unexpected error", bead.name, exc_info=exc)
    message = (
        f"unexpected error ({type(exc).__name__}: {exc}); the traceback is in the run's log: "
        "please report it"
    )
    return _failed(bead, message)


def _failed(
    bead: BeadPlan,
    message: str,
    issues: Sequence[Issue] = (),
    measurements: pd.DataFrame | None = None,
    *,
    written: Sequence[str] = (),
) -> BeadOutcome:
    """A bead's failure: its failure report, and none of its earlier runs' results but the
    tables this run ``written`` (so that its folder does not mix runs)."""
    log.info("%s: failed: %s", bead.name, message, extra={"bead_outcome": True})
    texts = tuple(i.text for i in issues)
    row = outputs.failed_row(bead.name, message, texts, kind=bead.kind)
    try:
        outputs.remove_stale_results(bead.out_dir, keep=written)
        bead_report.write_failure_report(bead, message, issues, measurements)
    except OSError as exc:  # the message already says why the bead failed
        log.debug("%s: failure report not written: %s", bead.name, exc)
    return BeadOutcome(bead.name, "failed", message, row, texts, tuple(issues))


def _skipped(bead: BeadPlan, reason: str) -> BeadOutcome:
    """A bead with nothing to analyse: its report says why."""
    log.info("%s: skipped: %s", bead.name, reason, extra={"bead_outcome": True})
    row = outputs.failed_row(bead.name, reason, (), status="skipped", kind=bead.kind)
    try:
        outputs.remove_stale_results(bead.out_dir, keep=())
        bead_report.write_failure_report(bead, reason, (), None, status="skipped")
    except OSError as exc:
        log.debug("%s: report not written: %s", bead.name, exc)
    return BeadOutcome(bead.name, "skipped", reason, row)


def speeds_to_fit(measurements: pd.DataFrame) -> tuple[pd.DataFrame, list[Issue]]:
    """The rotation speeds the fit uses, and an issue per speed left out or flagged.

    Speeds without a measured aspect ratio and those carrying an excluding flag
    (:data:`sdt_pipeline.flags.EXCLUDED_FLAGS`) are left out; other flags, but the
    informative ones, are only reported.
    """
    issues = []
    measured = np.isfinite(measurements["aspect_ratio"].to_numpy(float))
    keep = measured.copy()
    for i, row in measurements.iterrows():
        label = f"{row['rpm']:g} rpm ({row.get('recording', '')})"
        keep[i], issue = speed_issues(label, row["rpm"], row["flags"], measured=bool(measured[i]))
        if issue is not None:
            issues.append(issue)
    return measurements[keep].reset_index(drop=True), issues


def _bead_radius(bead: BeadPlan, measurements: pd.DataFrame) -> tuple[BeadR0, str]:
    """The bead's R0 for the fit and a phrase saying where the radius comes from."""
    r0 = bead_R0(measurements, experiment=bead.experiment)
    source = {
        "config": "experiment.toml",
        "volume": f"median volume-equivalent radius over {r0.n_rpm} rpm",
    }.get(r0.source, r0.source)
    return r0, source


def _check_settings(
    bead: BeadPlan, frames: pd.DataFrame, measurements: pd.DataFrame, r0: BeadR0
) -> list[Issue]:
    """The checks of the settings against the images (:mod:`sdt_pipeline.checks`), and the
    frames each recording lost (information, said once on the terminal)."""
    losses = checks.frame_losses(frames)
    for line in losses:
        log.warning("%s: %s", bead.name, line)
    issues = check_issues(checks.check_bead(frames, measurements, bead.experiment, r0))
    issues += [Issue(line, "info", line, "frames_lost") for line in losses]
    return [
        *issues,
        *(Issue(t, "info", t, "frames_outlier") for t in checks.frame_outliers(frames)),
    ]


def _too_few_speeds(
    to_fit: pd.DataFrame,
    measurements: pd.DataFrame,
    issues: list[Issue],
    method: str = DEFAULT_METHOD,
) -> str:
    """Why a bead cannot be fitted with the speeds left, naming those left out (empty when it
    can be fitted)."""
    min_points = METHODS[method].min_points
    if len(to_fit) >= min_points:
        return ""
    left_out = [i.short for i in issues if i.kind == LEFT_OUT]
    why = f": {'; '.join(left_out)}" if left_out else ""
    return (
        f"{len(to_fit)} of {len(measurements)} speed(s) can be fitted, fitting G0 and Gamma "
        f"needs at least {min_points}{why}"
        + (" (or --method contour: one speed)" if min_points > 1 and len(to_fit) else "")
    )


def _single_speed_method(to_fit: pd.DataFrame, options: AnalyzeOptions) -> AnalyzeOptions | None:
    """The options with the contour method when the default method was asked for and the
    d series has too few speeds for it but the outline fit has enough (None otherwise)."""
    if options.method != DEFAULT_METHOD or len(to_fit) >= METHODS[DEFAULT_METHOD].min_points:
        return None
    if len(to_fit) < METHODS["contour"].min_points:
        return None
    return replace(options, method="contour")


def _method_note(to_fit: pd.DataFrame, options: AnalyzeOptions) -> Issue:
    """The note saying that the method was chosen by the number of speeds."""
    text = (
        f"{len(to_fit)} speed(s) to fit: the d series needs at least"
        f" {METHODS[DEFAULT_METHOD].min_points}, so G0 and Gamma come from the steady frames'"
        f" whole outlines (method {options.method!r}, chosen automatically)"
    )
    return Issue(text, "info", f"method {options.method} (one speed)", "method_chosen")


def _fit(
    bead: BeadPlan,
    to_fit: pd.DataFrame,
    r0: BeadR0,
    options: AnalyzeOptions,
    frames: pd.DataFrame | None = None,
) -> FitResult:
    """G0 and Γ of the bead from the speeds ``to_fit`` (as ``sdt-fit measurements.csv``; the
    contour method also from the steady frames' outlines, ``frames`` the frame table)."""
    sample, optics = bead.experiment.sample, bead.experiment.optics
    extra = {}
    if options.method == "contour":
        extra["contours"] = contour.bead_outlines(bead, frames, to_fit)
    result = fit_measurements(
        to_fit,
        R0_um=r0.R0_um,
        R0_err_um=r0.R0_err_um,
        rho_bead_kg_m3=sample.rho_bead_kg_m3,
        rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
        rho_err_kg_m3=sample.rho_err_kg_m3,
        rpm_rel_err=bead.experiment.instrument.rpm_rel_err,
        pixel_size_rel_err=optics.pixel_size_err_um / optics.pixel_size_um,
        refractive_index_rel_err=optics.refractive_index_err / optics.refractive_index,
        R0_from_images=r0.source == "volume",
        method=options.method,
        aspect_ratio_rel_sys=ASPECT_RATIO_REL_ACCURACY,
        # None: the fit runs its direct DOLFINx check when DOLFINx is there.
        fe_check=None if options.use_fem else False,
        law_systematic=options.method != "paper",  # the laws' verdict in the errors
        source=str(bead.out_dir / "measurements.csv"),
        **bead_law_options(bead, options),
        **extra,
    )
    if options.method == "contour":  # G0(t) of a bead at one speed
        contour.write_time_windows(bead, frames, to_fit, result)
    return result


def _fit_and_report(
    bead: BeadPlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    issues: list[Issue],
    options: AnalyzeOptions,
    run: RunIdentity,
) -> BeadOutcome:
    """Check, fit G0 and Gamma, then write the overlays, fit.json and report.html of a bead."""
    to_fit, speed_warnings = speeds_to_fit(measurements)
    to_fit, speed_warnings, frames, measurements = contour.time_varying_speed(  # a setting gel
        bead, frames, measurements, to_fit, speed_warnings, options.method
    )
    issues = [*issues, *speed_warnings]
    tables = ("frames.csv", "measurements.csv")
    try:
        r0, R0_source = _bead_radius(bead, measurements)
        issues += _check_settings(bead, frames, measurements, r0)
        failures = [i.text for i in issues if i.severity == "failure"]
        if not failures and (chosen := _single_speed_method(to_fit, options)):
            options, issues = chosen, [*issues, _method_note(to_fit, chosen)]
        if not failures and (
            too_few := _too_few_speeds(to_fit, measurements, issues, options.method)
        ):
            failures = [too_few]
        if failures:
            return _failed(bead, "; ".join(failures), issues, measurements, written=tables)
        # the frame table only for the contour method (other fits take none)
        outlines = (frames,) if options.method == "contour" else ()
        result = _fit(bead, to_fit, r0, options, *outlines)
    except (SDTError, SolverConvergenceError) as exc:
        return _failed(bead, str(exc), issues, measurements, written=tables)
    issues += fit_issues(result)
    issues += check_issues(check_speeds(result, to_fit, bead.experiment))
    info = outputs.solver_info(result, options)
    table = measurements.copy()
    table["used_in_fit"] = outputs.used_in_fit(measurements, result)
    overlays, overlay_warnings = overlay_files.write_overlays(bead, frames, table, result, options)
    issues += [Issue(w, "info", w, "overlay") for w in overlay_warnings]
    status = status_of(issues)
    texts = [i.text for i in issues]
    fit_texts = set(result.warnings)
    bead_texts = [t for t in texts if t not in fit_texts]
    outputs.write_fit_json(
        bead,
        result,
        r0,
        R0_source,
        bead_texts,
        options,
        info,
        status=status,
        issues=issues,
        run=run,
    )
    row = outputs.fitted_row(bead.name, result, r0.R0_um, info, texts, status=status)
    bead_report.write_report(
        bead,
        table,
        result,
        overlays,
        issues,
        r0,
        R0_source,
        info,
        options,
        status=status,
        frames=frames,
    )
    log.info(
        "%s: %s: G0 = %.4g ± %.2g Pa, Gamma = %.4g ± %.2g mN/m",
        bead.name,
        status,
        result.G0_Pa,
        result.G0_err_Pa,
        result.Gamma_mN_m,
        result.Gamma_err_mN_m,
        extra={"bead_outcome": True},
    )
    return BeadOutcome(bead.name, status, row["message"], row, tuple(texts), tuple(issues))
