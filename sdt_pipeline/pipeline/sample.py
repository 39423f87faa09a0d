"""One sample (a bead, a liquid drop), from its cached frame tables to its results.

The steps every kind shares are here: the plan's and the frame stage's failures, the frame and
per-speed tables written, a run's notes, the record that lets a rerun reuse the results
(:func:`finish_sample_cached`), the status, the log line. The kind's own steps (aggregation,
checks, fit, overlays, report) are its :class:`~sdt_pipeline.kinds.SampleKind`'s in
:data:`sdt_pipeline.kinds.KINDS`: nothing here asks which kind a sample is.

A sample's status and warnings follow :mod:`sdt_pipeline.pipeline.status`. Any error reading or
writing one sample's files (permissions, a full disk) fails that sample, not the run.
"""

from __future__ import annotations

import logging
import warnings as pywarnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.errors import SDTError
from sdt_pipeline.kinds import SampleKind, kind_of
from sdt_pipeline.measure.run_segments import add_run_columns, run_notes
from sdt_pipeline.pipeline import outputs
from sdt_pipeline.pipeline.cache import (
    SampleAnalyses,
    forget_sample_records,
    read_sample_record,
    sample_key,
    sample_record_path,
    write_sample_record,
)
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan
from sdt_pipeline.pipeline.run import RunIdentity
from sdt_pipeline.pipeline.status import Issue, plan_issues, status_of, worth_changing
from solver import SolverConvergenceError

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = [
    "FITTED",
    "Checked",
    "Concluded",
    "SampleOutcome",
    "finish_sample",
    "finish_sample_cached",
    "unexpected_failure",
]

log = logging.getLogger(__name__)
#: The fitted statuses (a sample's record is kept for them).
FITTED = ("fitted", "fitted_with_warnings")
# The tables a sample's folder keeps when it fails after writing them.
_TABLES = ("frames.csv", "measurements.csv")


@dataclass(frozen=True)
class SampleOutcome:
    """The result of one sample: ``status`` is one of
    :data:`~sdt_pipeline.pipeline.status.STATUSES`.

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
        """How many of the sample's recordings were skipped (unreadable, no rpm...)."""
        return sum(i.kind == "recording_skipped" for i in self.issues)

    @property
    def unmatched_entries(self) -> tuple[str, ...]:
        """The sample's settings entries that match no recording, in a few words each."""
        return tuple(i.terminal for i in self.issues if i.kind == "setting_unmatched")


@dataclass(frozen=True)
class Checked:
    """What a kind's checks found before its fit: ``issues`` (a failure among them stops the
    sample), ``failure`` why the fit cannot run besides them ("" when it can), ``state``
    what the kind's fit and report take from its checks (a bead's speeds and radius);
    ``frames``, ``measurements``, ``options`` what the later steps take instead of the
    runner's when the checks changed them (None: unchanged)."""

    issues: tuple[Issue, ...] = ()
    failure: str = ""
    state: object = None
    frames: pd.DataFrame | None = None
    measurements: pd.DataFrame | None = None
    options: AnalyzeOptions | None = None

    def applied(
        self, frames: pd.DataFrame, measurements: pd.DataFrame, options: AnalyzeOptions
    ) -> tuple[pd.DataFrame, pd.DataFrame, AnalyzeOptions]:
        """The tables and options the fit, overlays and report take."""
        keep = lambda mine, given: given if mine is None else mine  # noqa: E731
        return (keep(self.frames, frames), keep(self.measurements, measurements),
                keep(self.options, options))  # fmt: skip


@dataclass(frozen=True)
class Concluded:
    """What a kind's report writes: the tables (``table`` the per-speed one as reported), the
    fit's result, the checks', the overlays ``(name, png)``, the issues and status, the
    options and the run."""

    frames: pd.DataFrame
    measurements: pd.DataFrame
    table: pd.DataFrame
    result: object
    checked: Checked
    overlays: tuple[tuple[str, bytes], ...]
    issues: tuple[Issue, ...]
    status: str
    options: AnalyzeOptions
    run: RunIdentity

    @property
    def texts(self) -> list[str]:
        """The issues' texts, in order."""
        return [i.text for i in self.issues]


def finish_sample_cached(
    sample: SamplePlan, analyses: SampleAnalyses, options: AnalyzeOptions, run: RunIdentity
) -> SampleOutcome:
    """:func:`finish_sample`, or its recorded outcome when nothing it depends on changed.

    A fitted sample's outcome is recorded last (``.cache/bead.<key>.json``), after all its
    files, and every older record is removed before the first of them is written: if a run is
    interrupted in between, or the sample fails, the next run redoes it. An ``OSError`` on the
    sample's files fails the sample with one line naming the file.
    """
    try:
        if sample.error is not None or sample.skip_reason is not None or analyses.write_error:
            forget_sample_records(sample.out_dir)
            return finish_sample(sample, analyses, options, run)
        marker = sample_record_path(sample.out_dir, sample_key(sample, analyses, options))
        record = None if options.force else read_sample_record(sample.out_dir, marker)
        if record is not None:
            log.info("%s: results up to date, reused (%s)", sample.name, marker.name)
            return _reused(sample, record, run)
        forget_sample_records(sample.out_dir)
        outcome = finish_sample(sample, analyses, options, run)
        if outcome.status in FITTED:
            issues = [i.to_dict() for i in outcome.issues]
            write_sample_record(sample.out_dir, marker, outcome.row, issues)
        return outcome
    except OSError as exc:
        return _failed(sample, outputs.os_error_message(exc))


def _reused(
    sample: SamplePlan, record: tuple[dict, tuple[dict, ...]], run: RunIdentity
) -> SampleOutcome:
    """The recorded outcome of a sample, its ``fit.json`` stamped with this run."""
    row, issue_dicts = record
    issues = tuple(Issue.from_dict(d) for d in issue_dicts)
    outputs.stamp_fit_json(sample.out_dir, run)
    texts = tuple(i.text for i in issues)
    return SampleOutcome(sample.name, row["status"], row["message"], row, texts, issues)


def finish_sample(
    sample: SamplePlan, analyses: SampleAnalyses, options: AnalyzeOptions, run: RunIdentity
) -> SampleOutcome:
    """Aggregate, check, fit, draw and write everything of one sample."""
    if sample.skip_reason is not None:
        return _failed(sample, sample.skip_reason, status="skipped")
    issues = plan_issues(sample.problems, sample.unmatched)
    if sample.error is not None or analyses.write_error is not None:
        return _failed(sample, sample.error or analyses.write_error, issues)
    issues += outputs.skipped_issues(analyses)
    frames = outputs.write_frames(sample, analyses)
    if frames is None:
        return _failed(sample, "no recording could be analysed", issues)
    kind = kind_of(sample.kind)
    try:
        measurements = kind.aggregate(frames, experiment=sample.experiment)
    except SDTError as exc:
        return _failed(sample, str(exc), issues, written=("frames.csv",))
    measurements = add_run_columns(measurements, frames, sample.recordings, sample.experiment)
    issues += [Issue(t, sev, short, "run") for sev, t, short in run_notes(measurements, frames)]
    measurements = outputs.write_measurements(sample, measurements)
    with pywarnings.catch_warnings(record=True) as caught:
        outcome = _conclude(kind, sample, frames, measurements, issues, options, run)
    library = tuple(f"{sample.name}: {w.category.__name__}: {w.message}" for w in caught)
    return outcome if not library else replace(outcome, library_warnings=library)


def _conclude(
    kind: SampleKind,
    sample: SamplePlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    issues: list[Issue],
    options: AnalyzeOptions,
    run: RunIdentity,
) -> SampleOutcome:
    """The kind's checks and fit, then its overlays, ``fit.json`` and report."""
    failed = {"measurements": measurements, "frames": frames, "written": _TABLES}
    try:
        checked = kind.checks(sample, frames, measurements, options)
        frames, measurements, options = checked.applied(frames, measurements, options)
        failed = {"measurements": measurements, "frames": frames, "written": _TABLES}
        issues = [*issues, *checked.issues]
        failures = [i.text for i in issues if i.severity == "failure"]
        if failures or checked.failure:
            return _failed(sample, "; ".join(failures) or checked.failure, issues, **failed)
        result, found = kind.fit(sample, frames, measurements, checked, options)
    except (SDTError, SolverConvergenceError) as exc:
        return _failed(sample, str(exc), issues, **failed)
    issues += found
    table, overlays, overlay_warnings = kind.overlays(sample, frames, measurements, result, options)
    issues += [Issue(w, "info", w, "overlay") for w in overlay_warnings]
    status = status_of(issues)
    done = Concluded(
        frames, measurements, table, result, checked, tuple(overlays), tuple(issues), status,
        options, run,
    )  # fmt: skip
    row = kind.report(sample, done)
    headline = kind.headline(result)
    log.info("%s: %s: %s", sample.name, status, headline, extra={"bead_outcome": True})
    return SampleOutcome(sample.name, status, row["message"], row, tuple(done.texts), done.issues)


def unexpected_failure(sample: SamplePlan, exc: Exception) -> SampleOutcome:
    """A sample whose finish raised what no check foresaw (a bug): it fails, saying so, with
    the traceback in the run's log; the other samples go on."""
    log.debug("%s: unexpected error", sample.name, exc_info=exc)
    message = (
        f"unexpected error ({type(exc).__name__}: {exc}); the traceback is in the run's log: "
        "please report it"
    )
    return _failed(sample, message)


def _failed(
    sample: SamplePlan,
    message: str,
    issues: Sequence[Issue] = (),
    measurements: pd.DataFrame | None = None,
    frames: pd.DataFrame | None = None,
    *,
    written: Sequence[str] = (),
    status: str = "failed",
) -> SampleOutcome:
    """A sample that failed (or had nothing to analyse): its report says why; none of an
    earlier run's results stay but the tables this run ``written`` (so that its folder does
    not mix runs)."""
    log.info("%s: %s: %s", sample.name, status, message, extra={"bead_outcome": True})
    texts = tuple(i.text for i in issues)
    row = outputs.failed_row(sample.name, message, texts, status=status, kind=sample.kind)
    try:
        outputs.remove_stale_results(sample.out_dir, keep=written)
        kind_of(sample.kind).failure_report(
            sample, message, tuple(issues), measurements, frames, status
        )
    except OSError as exc:  # the message already says why the sample failed
        log.debug("%s: report not written: %s", sample.name, exc)
    return SampleOutcome(sample.name, status, message, row, texts, tuple(issues))
