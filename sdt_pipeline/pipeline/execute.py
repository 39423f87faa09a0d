"""Running a plan: the per-recording analyses (cached, in a process pool), then every bead.

Whether a frame table was computed now or read from the cache, a bead's results are built from
the cache file, so a rerun, an interrupted-then-completed run and a parallel run give identical
files.
"""

from __future__ import annotations

import concurrent.futures
import logging
import multiprocessing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from sdt_pipeline.config import Experiment
from sdt_pipeline.errors import SDTError
from sdt_pipeline.measure import analyze_recording
from sdt_pipeline.pipeline import outputs
from sdt_pipeline.pipeline.bead import BeadOutcome, finish_bead_cached
from sdt_pipeline.pipeline.cache import BeadAnalyses, cache_path, prune_cache, recording_cache_key
from sdt_pipeline.pipeline.plan import RunPlan
from sdt_pipeline.recordings import Recording

__all__ = ["ProgressCallback", "RunResult", "run_plan"]

log = logging.getLogger(__name__)

ProgressCallback = Callable[[str], None]


@dataclass(frozen=True)
class RunResult:
    """All beads of a run and the summary table written to ``summary_path``."""

    beads: tuple[BeadOutcome, ...]
    summary: pd.DataFrame
    summary_path: Path

    @property
    def all_fitted(self) -> bool:
        """True when every bead was fitted."""
        return all(b.status == "fitted" for b in self.beads)


@dataclass(frozen=True)
class _Task:
    """One recording to analyse, and where its frame table goes (plain, picklable data)."""

    bead: str
    recording: Recording
    experiment: Experiment
    cache_file: Path


def run_plan(plan: RunPlan, *, progress: ProgressCallback | None = None) -> RunResult:
    """Analyse, fit and report every bead of ``plan``; write ``summary.csv``.

    Parameters
    ----------
    plan : RunPlan
        From :func:`~sdt_pipeline.pipeline.plan_run`.
    progress : callable, optional
        Called with a short description after each recording and each bead
        (``plan.n_steps`` calls in all).

    Returns
    -------
    RunResult
        One outcome per bead, in plan order, and the summary table.
    """
    outputs.remove_stale_temporaries(plan.out_dir)
    analyses, tasks = _cached_analyses(plan, progress)
    outcomes = _run_tasks(tasks, jobs=plan.options.jobs, progress=progress)
    for i, task in enumerate(tasks):
        if outcomes[i] is not None:
            analyses[task.bead].skipped[task.recording.name] = outcomes[i]
            log.warning("%s: skipped %s: %s", task.bead, task.recording.name, outcomes[i])
        else:
            prune_cache(task.cache_file)
    results = []
    for bead in plan.beads:
        results.append(finish_bead_cached(bead, analyses[bead.name], plan.options))
        if progress is not None:
            progress(f"{bead.name} fitted" if results[-1].status == "fitted" else bead.name)
    summary, summary_path = outputs.write_summary(plan.out_dir, [r.row for r in results])
    return RunResult(tuple(results), summary, summary_path)


def _cached_analyses(
    plan: RunPlan, progress: ProgressCallback | None
) -> tuple[dict[str, BeadAnalyses], list[_Task]]:
    """Each bead's cache files, by bead name, and the recordings whose file is not there yet
    (all of them with ``options.force``)."""
    tasks: list[_Task] = []
    analyses = {bead.name: BeadAnalyses() for bead in plan.beads}
    for bead in plan.beads:
        for recording in bead.recordings:
            key = recording_cache_key(recording, bead.experiment)
            path = cache_path(bead.out_dir, recording, key)
            analyses[bead.name].cache_files[recording.name] = path
            if path.is_file() and not plan.options.force:
                log.info("%s: %s: using cached analysis (%s)", bead.name, recording.name, path.name)
                if progress is not None:
                    progress(f"{bead.name}/{recording.name} (cached)")
                continue
            tasks.append(_Task(bead.name, recording, bead.experiment, path))
    return analyses, tasks


def _analyze_task(task: _Task) -> str | None:
    """Analyse one recording and cache its frame table; return None, or why it was skipped.

    Runs in worker processes, so it takes and returns plain picklable data.
    """
    try:
        frames = analyze_recording(task.recording, task.experiment)
    except SDTError as exc:
        return str(exc)
    except Exception as exc:  # a batch must survive one odd file; the message says it is a bug
        return (
            f"{task.recording.path}: unexpected {type(exc).__name__} in the frame analysis "
            f"({exc}); please report it"
        )
    outputs.write_csv(task.cache_file, frames)
    return None


def _run_tasks(
    tasks: Sequence[_Task], *, jobs: int, progress: ProgressCallback | None
) -> dict[int, str | None]:
    """Run ``_analyze_task`` on every task (in a process pool when ``jobs > 1``)."""
    outcomes: dict[int, str | None] = {}

    def done(i: int, outcome: str | None) -> None:
        outcomes[i] = outcome
        if progress is not None:
            progress(f"{tasks[i].bead}/{tasks[i].recording.name}")

    if jobs <= 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            done(i, _analyze_task(task))
        return outcomes
    # "spawn": workers start clean, without this process's threads (progress bar) or MPI state.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)), mp_context=context
    ) as pool:
        futures = {pool.submit(_analyze_task, task): i for i, task in enumerate(tasks)}
        try:
            for future in concurrent.futures.as_completed(futures):
                done(futures[future], future.result())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return outcomes
