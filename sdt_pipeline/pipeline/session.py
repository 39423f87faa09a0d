"""The one library call behind ``sdt-analyze`` and :func:`sdt_pipeline.analyze`: options by
name, validated before any work, then plan, lock and run.

Both faces parse what they are given into one :class:`~sdt_pipeline.pipeline.AnalyzeOptions`
(:func:`options_from_keywords`) and call :func:`analyze_folder`; the command line adds its log
file and progress bar through ``session``, a notebook its own progress callback.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import logging
import os
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from pathlib import Path

from sdt_pipeline.errors import ConfigError
from sdt_pipeline.pipeline.execute import ProgressCallback, RunResult, run_plan
from sdt_pipeline.pipeline.plan import AnalyzeOptions, RunPlan, plan_run
from sdt_pipeline.pipeline.run import lock_output

__all__ = ["OPTION_NAMES", "Session", "analyze_folder", "default_jobs", "options_from_keywords"]

log = logging.getLogger(__name__)

#: Keyword options and the ``sdt-analyze`` flag each stands for.
OPTION_NAMES: dict[str, str] = {
    "method": "--method",
    "law": "--law",
    "law_params": "--law-param NAME=VALUE (a dict here)",
    "config": "--config",
    "overlays": "--overlays",
    "figures": "--figures",
    "use_fem": "--no-fem (use_fem=False)",
    "force": "--force",
    "jobs": "--jobs",
}
# Options of the command line that are no analysis option, and what stands for them here.
_NOT_OPTIONS = {
    "out": "give it as analyze()'s second argument, out=",
    "quiet": "a progress callback is the caller's (analyze(progress=...))",
    "strict": "check Analysis.strictly_fitted",
    "list": "sdt_pipeline.recordings.describe_run lists a folder",
    "no_fem": "use use_fem=False",
    "law_param": "use law_params={'name': value}",
}
# A session: given the plan, the context in which it runs, yielding the progress callback.
Session = Callable[[RunPlan], AbstractContextManager[ProgressCallback | None]]


def default_jobs() -> int:
    """Processes of a run by default: three quarters of the cores this process may use, rounded
    up, or 1 when other work keeps them all busy."""
    from sdt_pipeline.measure.workers import default_jobs as jobs

    return jobs()


def _check_types(options: Mapping[str, object]) -> None:
    """One-line errors for values of the wrong kind (the dataclass checks ranges)."""
    for name in ("force", "use_fem"):
        if name in options and not isinstance(options[name], bool):
            raise ConfigError(f"{name}: expected True or False, got {options[name]!r}")
    jobs = options.get("jobs", 1)
    if isinstance(jobs, bool) or not isinstance(jobs, int):
        raise ConfigError(f"jobs: expected a positive integer, got {jobs!r}")
    config = options.get("config")
    if config is not None and not isinstance(config, str | os.PathLike):
        raise ConfigError(f"config: expected the path of an experiment.toml, got {config!r}")
    params = options.get("law_params", {})
    if not isinstance(params, Mapping) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in params.values()
    ):
        raise ConfigError(
            f"law_params: expected a dict of parameter name -> number, got {params!r}"
        )


def options_from_keywords(**options: object) -> AnalyzeOptions:
    """The options of a run from their names (:data:`OPTION_NAMES`), every one checked.

    Unset options take ``sdt-analyze``'s defaults (``jobs``: :func:`default_jobs`).

    Raises
    ------
    TypeError
        An unknown option (the message names the ones there are, or the one meant).
    ConfigError
        A value of the wrong kind or out of its range (the message names the option).
    """
    unknown = [k for k in options if k not in OPTION_NAMES]
    if unknown:
        name = unknown[0]
        hint = _NOT_OPTIONS.get(name)
        if hint is None:
            close = difflib.get_close_matches(name, OPTION_NAMES, n=1)
            hint = f"did you mean {close[0]!r}?" if close else ""
        known = ", ".join(OPTION_NAMES)
        raise TypeError(f"unknown option {name!r}{': ' + hint if hint else ''} (options: {known})")
    _check_types(options)
    values = dict(options)
    values.setdefault("jobs", default_jobs())
    if values.get("config") is not None:
        values["config"] = Path(values["config"])
    values["law_params"] = {str(k): float(v) for k, v in values.get("law_params", {}).items()}
    return AnalyzeOptions(**values)


def _with_available_fem(options: AnalyzeOptions) -> AnalyzeOptions:
    """``use_fem`` off, said once, when DOLFINx is not importable."""
    import solver

    if options.use_fem and not solver.fem_available():
        log.warning("DOLFINx is not available: using the model table only (as --no-fem)")
        return dataclasses.replace(options, use_fem=False)
    return options


def analyze_folder(
    video_dir: str | os.PathLike,
    *,
    out_dir: str | os.PathLike | None = None,
    options: AnalyzeOptions,
    progress: ProgressCallback | None = None,
    session: Session | None = None,
) -> tuple[RunPlan, RunResult]:
    """Plan a run of ``video_dir``, hold its output folder and run it.

    Parameters
    ----------
    video_dir : path
        A sample folder, or a folder of sample folders.
    out_dir : path, optional
        Where results go (default ``video_dir/sdt_results``).
    options : AnalyzeOptions
        From :func:`options_from_keywords` (or ``sdt-analyze``'s arguments).
    progress : callable, optional
        Called with a short text after each step (a recording, a sample's fit and report).
    session : callable, optional
        Given the plan, a context manager to run in, that yields the progress callback
        (the command line's log file and progress bar); ``progress`` is ignored with it.

    Returns
    -------
    (RunPlan, RunResult)

    Raises
    ------
    ConfigError, RecordingError
        A usage error found while planning (nothing analysed yet).
    OutputLockedError
        Another run writes into the output folder.
    """
    plan = plan_run(video_dir, out_dir=out_dir, options=_with_available_fem(options))
    context = session(plan) if session is not None else contextlib.nullcontext(progress)
    with lock_output(plan.out_dir), context as callback:
        result = run_plan(plan, progress=callback)
    return plan, result
