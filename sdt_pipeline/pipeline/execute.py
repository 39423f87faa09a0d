"""Running a plan: the per-recording analyses (cached, in a process pool), then every sample.

Whether a frame table was computed now or read from the cache, a sample's results are built from
the cache file, so a rerun, an interrupted-then-completed run and a parallel run give identical
files. The run holds the output folder's lock throughout, marks the folder ``INCOMPLETE`` until
its ``summary.csv`` (this run's samples only) is written, and stamps its identity on every sample
(:mod:`~sdt_pipeline.pipeline.run`). Python warnings raised by the libraries while analysing go
to the log (``sdt_pipeline.pipeline.library``, debug level), not to standard error.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.pipeline import outputs
from sdt_pipeline.pipeline.cache import (
    CACHE_DIR_NAME,
    SampleAnalyses,
    cache_path,
    content_digests,
    prune_cache,
    recording_cache_key,
)
from sdt_pipeline.pipeline.frame_tasks import FrameTask as _Task
from sdt_pipeline.pipeline.frame_tasks import TaskOutcome as _TaskOutcome
from sdt_pipeline.pipeline.frame_tasks import run_frame_tasks
from sdt_pipeline.pipeline.plan import RunPlan, SamplePlan
from sdt_pipeline.pipeline.preload import preload_report_modules
from sdt_pipeline.pipeline.run import RunIdentity, lock_output, mark_complete, mark_incomplete
from sdt_pipeline.pipeline.sample import SampleOutcome, finish_sample_cached, unexpected_failure

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = ["FRAME_STAGE_DONE", "ProgressCallback", "RunResult", "run_plan"]

log = logging.getLogger(__name__)

#: How the run's log says that the frame stage is over (the finish of the samples follows).
FRAME_STAGE_DONE = "frame stage done:"
# Python warnings of numpy, OpenCV, matplotlib... raised while analysing, with what they concern.
library_log = logging.getLogger("sdt_pipeline.pipeline.library")

ProgressCallback = Callable[[str], None]


@dataclass(frozen=True)
class RunResult:
    """All samples of a run and the summary table written to ``summary_path``.

    ``summary_error`` says why ``summary.csv`` could not be written (else None);
    ``library_warnings`` are the Python warnings the libraries raised (each with the sample or
    recording it concerns), which went to the log.
    """

    samples: tuple[SampleOutcome, ...]
    summary: pd.DataFrame
    summary_path: Path
    run: RunIdentity | None = None
    summary_error: str | None = None
    library_warnings: tuple[str, ...] = ()

    @property
    def all_fitted(self) -> bool:
        """True when every sample was fitted (with or without warnings) or skipped."""
        return not self.any_failed

    @property
    def any_failed(self) -> bool:
        """True when a sample failed or the summary could not be written."""
        return self.summary_error is not None or any(b.status == "failed" for b in self.samples)

    @property
    def recordings_skipped(self) -> int:
        """Recordings skipped over all samples (unreadable, no rpm...)."""
        return sum(b.recordings_skipped for b in self.samples)

    @property
    def strictly_fitted(self) -> bool:
        """True when every sample is plain ``fitted`` and no recording was skipped
        (``sdt-analyze --strict``)."""
        return (
            not self.any_failed
            and all(b.status == "fitted" for b in self.samples)
            and self.recordings_skipped == 0
        )


def run_plan(plan: RunPlan, *, progress: ProgressCallback | None = None) -> RunResult:
    """Analyse, fit and report every sample of ``plan``; write ``summary.csv``.

    Parameters
    ----------
    plan : RunPlan
        From :func:`~sdt_pipeline.pipeline.plan_run`.
    progress : callable, optional
        Called with a short description after each recording and each sample
        (``plan.n_steps`` calls in all).

    Returns
    -------
    RunResult
        One outcome per sample, in plan order, and the summary table.

    Raises
    ------
    OutputLockedError
        Another run is writing into ``plan.out_dir``.
    """
    with lock_output(plan.out_dir) as lock:
        run = RunIdentity.start(plan)
        outputs.remove_stale_temporaries(plan.out_dir)
        mark_incomplete(plan.out_dir, run, lock=lock)
        # the summary of an earlier run would describe samples this run is about to rewrite
        (plan.out_dir / "summary.csv").unlink(missing_ok=True)
        analyses, tasks = _cached_analyses(plan, progress)
        outcomes = _run_tasks(tasks, jobs=plan.options.jobs, progress=progress)
        library = _record_outcomes(tasks, outcomes, analyses)
        results = []
        for sample in plan.samples:
            try:
                results.append(
                    finish_sample_cached(sample, analyses[sample.name], plan.options, run)
                )
            except Exception as exc:  # a bug in one sample's finish costs that sample only
                results.append(unexpected_failure(sample, exc))
            if progress is not None:
                progress(f"{sample.name} {results[-1].status}")
        for outcome in results:
            library += _log_library_warnings(outcome.library_warnings)
        summary_path = plan.out_dir / "summary.csv"
        try:
            rows = [_with_kind(b, r.row) for b, r in zip(plan.samples, results, strict=True)]
            summary, summary_path = outputs.write_summary(plan.out_dir, rows, run_id=run.id)
        except OSError as exc:
            error = f"{summary_path}: cannot be written ({exc.strerror or exc})"
            return RunResult(tuple(results), pd.DataFrame(), summary_path, run, error, library)
        mark_complete(plan.out_dir)
    return RunResult(tuple(results), summary, summary_path, run, None, library)


def _with_kind(sample: SamplePlan, row: dict) -> dict:
    """The summary row with its ``kind`` (the sample's; empty when the settings did not load)."""
    if isinstance(row.get("kind"), str):
        return row
    return {**row, "kind": sample.experiment.kind if sample.experiment is not None else ""}


def _record_outcomes(
    tasks: Sequence[_Task], outcomes: dict[int, _TaskOutcome], analyses: dict[str, SampleAnalyses]
) -> tuple[str, ...]:
    """Note each recording's outcome in its sample's analyses; the library warnings raised."""
    library: tuple[str, ...] = ()
    for i, task in enumerate(tasks):
        outcome = outcomes[i]
        library += _log_library_warnings(outcome.warnings)
        if outcome.write_error is not None:
            entry = analyses[task.sample]
            entry.write_error = entry.write_error or outcome.write_error
        elif outcome.skipped is not None:
            analyses[task.sample].skipped[task.recording.name] = outcome.skipped
            log.warning("%s: skipped %s: %s", task.sample, task.recording.name, outcome.skipped)
        else:
            prune_cache(task.cache_file)
    return library


def _log_library_warnings(messages: Sequence[str]) -> tuple[str, ...]:
    for message in messages:
        library_log.debug("%s", message)
    return tuple(messages)


def _cached_analyses(
    plan: RunPlan, progress: ProgressCallback | None
) -> tuple[dict[str, SampleAnalyses], list[_Task]]:
    """Each sample's cache files, by sample name, and the recordings whose file is not there yet
    (all of them with ``options.force``)."""
    tasks: list[_Task] = []
    cached = 0
    analyses = {sample.name: SampleAnalyses() for sample in plan.samples}
    writable = []
    for sample in plan.samples:
        if sample.recordings and (error := _cache_folder_error(sample.out_dir)):
            analyses[sample.name].write_error = error  # it fails; nothing to analyse for it
            continue
        writable.append(sample)
    contents = content_digests(r.path for sample in writable for r in sample.recordings)
    for sample in writable:
        for recording in sample.recordings:
            content = contents[Path(recording.path)]
            key = recording_cache_key(recording, sample.experiment, content=content)
            path = cache_path(sample.out_dir, recording, key)
            analyses[sample.name].cache_files[recording.name] = path
            if path.is_file() and not plan.options.force:
                # each in the log; the terminal gets one line for them all (below)
                log.debug(
                    "%s: %s: using cached analysis (%s)", sample.name, recording.name, path.name
                )
                cached += 1
                if progress is not None:
                    progress(f"{sample.name}/{recording.name} (cached)")
                continue
            tasks.append(_Task(sample.name, recording, sample.experiment, path))
    if cached:
        log.info(
            "%d of %d recording(s) from the cache (--force measures them again)",
            cached,
            cached + len(tasks),
        )
    return analyses, tasks


def _cache_folder_error(sample_out: Path) -> str | None:
    """Why the sample's cache folder cannot be made (a file in its place...), else None."""
    try:
        (sample_out / CACHE_DIR_NAME).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return outputs.os_error_message(exc)
    return None


def _run_tasks(
    tasks: Sequence[_Task], *, jobs: int, progress: ProgressCallback | None
) -> dict[int, _TaskOutcome]:
    """Analyse every task's recording and cache its frame table (in worker processes when
    ``jobs > 1``; :mod:`~sdt_pipeline.pipeline.frame_tasks`)."""
    outcomes: dict[int, _TaskOutcome] = {}

    def done(i: int, outcome: _TaskOutcome) -> None:
        outcomes[i] = outcome
        if progress is not None:
            progress(f"{tasks[i].sample}/{tasks[i].recording.name}")

    if tasks:
        # the fit's and the report's modules, meanwhile
        preload_report_modules(dict.fromkeys(t.experiment.kind for t in tasks))
        start = time.perf_counter()
        run_frame_tasks(tasks, jobs=jobs, done=done)
        # in the log: where a run's time goes (benchmarks/bench_pipeline.py reads this line)
        log.debug(
            "%s %d recording(s) in %.2f s",
            FRAME_STAGE_DONE,
            len(tasks),
            time.perf_counter() - start,
        )
    return outcomes
