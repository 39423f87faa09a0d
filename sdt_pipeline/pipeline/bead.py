"""The bead kind's finish steps (:data:`sdt_pipeline.kinds.KINDS`): choose the speeds to fit,
check the settings against the images, fit G0 and Γ, draw the overlays, write ``fit.json`` and
the report. The steps every kind shares (the tables, the record, the status) are
:mod:`sdt_pipeline.pipeline.sample`'s.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from sdt_pipeline import checks
from sdt_pipeline.errors import SDTError
from sdt_pipeline.fit import DEFAULT_METHOD, METHODS, FitResult, fit_measurements
from sdt_pipeline.measure import BeadR0, aspect_ratio_rel_accuracy, bead_R0
from sdt_pipeline.pipeline import bead_report, contour, figures_ahead, outputs, overlay_files
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan, bead_law_options
from sdt_pipeline.pipeline.sample import Checked, Concluded
from sdt_pipeline.pipeline.status import (
    LEFT_OUT,
    Issue,
    check_issues,
    fit_issues,
    speed_issues,
)
from sdt_pipeline.speed_check import check_speeds

__all__ = [
    "bead_headline",
    "bead_overlays",
    "check_bead",
    "fit_bead",
    "report_bead",
    "speeds_to_fit",
    "write_bead_failure_report",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _BeadChecked:
    """What a bead's fit and report take from its checks: the speeds to fit, the radius and
    where it comes from."""

    to_fit: pd.DataFrame
    r0: BeadR0
    R0_source: str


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


def _bead_radius(bead: SamplePlan, measurements: pd.DataFrame) -> tuple[BeadR0, str]:
    """The bead's R0 for the fit and a phrase saying where the radius comes from."""
    r0 = bead_R0(measurements, experiment=bead.experiment)
    source = {
        "config": "experiment.toml",
        "volume": f"median volume-equivalent radius over {r0.n_rpm} rpm",
    }.get(r0.source, r0.source)
    return r0, source


def _check_settings(
    bead: SamplePlan, frames: pd.DataFrame, measurements: pd.DataFrame, r0: BeadR0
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
    if not len(to_fit):  # no method can fit none: why they are left out is all there is
        return f"0 of {len(measurements)} speed(s) can be fitted{why}"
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
    bead: SamplePlan,
    to_fit: pd.DataFrame,
    r0: BeadR0,
    options: AnalyzeOptions,
    frames: pd.DataFrame | None = None,
    *,
    measurements: pd.DataFrame | None = None,
) -> FitResult:
    """G0 and Γ of the bead from the speeds ``to_fit`` (as ``sdt-fit measurements.csv``; the
    contour method also from the steady frames' outlines, ``frames`` the frame table); with
    ``measurements`` (the per-speed table), the report's figures start from the fitted curve
    while the fit weighs the laws (:func:`bead_report.start_figures`)."""
    sample, optics = bead.experiment.sample, bead.experiment.optics
    extra = {}
    if options.method == "contour":
        extra["contours"] = contour.bead_outlines(bead, frames, to_fit)
    if measurements is not None:
        extra["on_curve"] = bead_report.start_figures(bead, measurements, r0, options)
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
        aspect_ratio_rel_sys=aspect_ratio_rel_accuracy(
            optics.pixel_size_um / optics.refractive_index, to_fit["d_min_um"]
        ),
        # None: the fit runs its direct DOLFINx check when DOLFINx is there.
        fe_check=None if options.use_fem else False,
        law_systematic=options.method != "paper",  # the laws' verdict in the errors
        source=str(bead.out_dir / "measurements.csv"),
        **bead_law_options(bead, options),
        **extra,
    )
    if options.method == "contour":  # G0(t) of a bead at one speed
        result = contour.with_windows(bead, frames, to_fit, result)
    return result


def check_bead(
    bead: SamplePlan, frames: pd.DataFrame, measurements: pd.DataFrame, options: AnalyzeOptions
) -> Checked:
    """The speeds to fit, the bead's radius and the settings checked against the images; why
    the bead cannot be fitted with the speeds left (the bead kind's ``checks``). With one
    speed the default method gives way to the contour fit, and a one-speed gel that never
    settles is kept for it (its tables then as re-aggregated: ``Checked``'s overrides)."""
    to_fit, issues = speeds_to_fit(measurements)
    # one speed: the default method gives way to the contour fit (below), a setting gel too
    one_speed = options.method == DEFAULT_METHOD and len(measurements) == 1
    to_fit, issues, frames, measurements = contour.time_varying_speed(  # a setting gel
        bead, frames, measurements, to_fit, issues, "contour" if one_speed else options.method
    )
    try:
        r0, R0_source = _bead_radius(bead, measurements)
        issues += _check_settings(bead, frames, measurements, r0)
    except SDTError as exc:
        return Checked(tuple(issues), str(exc))
    failed = any(i.severity == "failure" for i in issues)
    if not failed and (chosen := _single_speed_method(to_fit, options)):
        options, issues = chosen, [*issues, _method_note(to_fit, chosen)]
    too_few = _too_few_speeds(to_fit, measurements, issues, options.method)
    state = _BeadChecked(to_fit, r0, R0_source)
    return Checked(tuple(issues), too_few, state, frames, measurements, options)


def fit_bead(
    bead: SamplePlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    checked: Checked,
    options: AnalyzeOptions,
) -> tuple[FitResult, list[Issue]]:
    """G0 and Γ of the bead, and the fit's and the speeds' findings (the bead kind's
    ``fit``)."""
    state = checked.state
    # the frame table only for the contour method (other fits take none)
    outlines = (frames,) if options.method == "contour" else ()
    result = _fit(bead, state.to_fit, state.r0, options, *outlines, measurements=measurements)
    issues = fit_issues(result)
    issues += check_issues(check_speeds(result, state.to_fit, bead.experiment))
    return result, issues


def bead_overlays(
    bead: SamplePlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    result: FitResult,
    options: AnalyzeOptions,
) -> tuple[pd.DataFrame, list[tuple[str, bytes]], list[str]]:
    """The per-speed table with ``used_in_fit``, the overlay figures and what could not be
    drawn (the bead kind's ``overlays``)."""
    table = outputs.reported_table(measurements, result)
    overlays, warnings = overlay_files.write_overlays(bead, frames, table, result, options)
    return table, overlays, warnings


def report_bead(bead: SamplePlan, done: Concluded) -> dict:
    """Write the bead's ``fit.json`` and ``report.html``; its summary row (the bead kind's
    ``report``)."""
    result, state, options = done.result, done.checked.state, done.options
    info = outputs.solver_info(result, options)
    fit_texts = set(result.warnings)
    bead_texts = [t for t in done.texts if t not in fit_texts]
    outputs.write_fit_json(
        bead,
        result,
        state.r0,
        state.R0_source,
        bead_texts,
        options,
        info,
        status=done.status,
        issues=done.issues,
        run=done.run,
    )
    row = outputs.fitted_row(
        bead.name, result, state.r0.R0_um, info, done.texts, status=done.status
    )
    bead_report.write_report(
        bead,
        done.table,
        result,
        done.overlays,
        done.issues,
        state.r0,
        state.R0_source,
        info,
        options,
        status=done.status,
        frames=done.frames,
    )
    return row


def bead_headline(result: FitResult) -> str:
    """The bead's result in a few words, for the log (the bead kind's ``headline``)."""
    return (
        f"G0 = {result.G0_Pa:.4g} ± {result.G0_err_Pa:.2g} Pa, "
        f"Gamma = {result.Gamma_mN_m:.4g} ± {result.Gamma_err_mN_m:.2g} mN/m"
    )


def write_bead_failure_report(
    bead: SamplePlan,
    message: str,
    issues: Sequence[Issue],
    measurements: pd.DataFrame | None,
    frames: pd.DataFrame | None,
    status: str,
) -> None:
    """The report of a bead that failed or was skipped (the bead kind's ``failure_report``;
    a bead's failure page shows its speeds, not its frames)."""
    bead_report.write_failure_report(bead, message, issues, measurements, status=status)
    figures_ahead.discard()  # figures started for a fit that came to nothing
