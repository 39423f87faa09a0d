"""The batch analysis behind ``sdt-analyze``: find beads, analyse recordings (cached, in parallel),
aggregate per rpm, fit G0 and Γ, and write every result file atomically.

Two steps, so that usage errors surface before any work is done:

>>> plan = plan_run(video_dir, options=AnalyzeOptions(jobs=2))     # doctest: +SKIP
>>> result = run_plan(plan, progress=lambda what: bar.update())     # doctest: +SKIP

One concern per module:

- :mod:`~sdt_pipeline.pipeline.plan`: the options, the beads and recordings (:func:`plan_run`);
- :mod:`~sdt_pipeline.pipeline.cache`: hashes of recordings, settings and code; cache files;
- :mod:`~sdt_pipeline.pipeline.code_graph`: the import graph (what a stage's code is);
- :mod:`~sdt_pipeline.pipeline.execute`: the process pool and the run (:func:`run_plan`);
- :mod:`~sdt_pipeline.pipeline.sample`: one sample from its frame tables to its results (the
  steps every kind shares; each kind's own are its entry of :data:`sdt_pipeline.kinds.KINDS`);
- :mod:`~sdt_pipeline.pipeline.bead`: the bead kind's checks, fit, overlays and report;
- :mod:`~sdt_pipeline.pipeline.status`: what a result is worth (statuses, warning severities);
- :mod:`~sdt_pipeline.pipeline.run`: the output folder's lock, the run's identity, the mark of
  an unfinished run;
- :mod:`~sdt_pipeline.pipeline.outputs`: the files written (layout below);
- :mod:`~sdt_pipeline.pipeline.overlay_files`: the overlay figures.
- :mod:`~sdt_pipeline.pipeline.bead_report`: a bead's report and its figures as files;
- :mod:`~sdt_pipeline.pipeline.session`: the options by name and the one call of a whole run
  (:func:`analyze_folder`), behind both ``sdt-analyze`` and :func:`sdt_pipeline.analyze`.

Result layout (``plan.out_dir``, by default ``VIDEO_DIR/sdt_results``)::

    summary.csv                 one row per bead of the last run (SUMMARY_COLUMNS, run_id)
    .lock                       while a run writes here: its pid, host, start time
    INCOMPLETE                  while a run writes here, or after it was interrupted
    <bead>/frames.csv           one row per frame, all recordings
    <bead>/measurements.csv     one row per rpm
    <bead>/fit.json             FitResult.to_dict() (as sdt-fit) + bead, inputs, settings,
                                version, solver, status, sample_warnings, run
    <bead>/report.html          self-contained report
    <bead>/figures/<name>.png   the report's figures as files (.svg/.pdf too: options.figures)
    <bead>/overlays/<recording>.png
    <bead>/.cache/<recording>.<key>.csv   per-recording frame tables, reused by reruns
    <bead>/.cache/bead.<key>.json         a fitted bead's summary row, written last

Per-recording results are cached under a key that hashes the recording's content, the analysis
settings (the bead's experiment settings and rpm), the package version and the source of the
frame-analysis code (every module ``FRAME_CODE_MODULES`` import, solver's included:
:mod:`~sdt_pipeline.pipeline.code_graph`). A bead whose recordings, settings, options, model
table and fit/report code (what ``FIT_CODE_MODULES`` import) are all unchanged keeps its fit
and report.

Log lines (what was skipped and why, cache use) go to the ``logging`` loggers of these modules
(children of ``sdt_pipeline.pipeline``); no printing here.
"""

from sdt_pipeline import __version__
from sdt_pipeline.fit import METHODS
from sdt_pipeline.flags import EXCLUDED_FLAGS, INFORMATIVE_FLAGS
from sdt_pipeline.overlay import OverlayData, overlay_contours
from sdt_pipeline.pipeline.cache import (
    CACHE_DIR_NAME,
    CACHE_KEY_HEX,
    FIT_CODE_MODULES,
    FRAME_CODE_MODULES,
    cache_path,
    code_fingerprint,
    recording_cache_key,
)
from sdt_pipeline.pipeline.execute import ProgressCallback, RunResult, run_plan
from sdt_pipeline.pipeline.outputs import SUMMARY_COLUMNS, read_table
from sdt_pipeline.pipeline.plan import (
    DEFAULT_OUT_NAME,
    OVERLAY_MODES,
    AnalyzeOptions,
    RunPlan,
    SamplePlan,
    plan_run,
)
from sdt_pipeline.pipeline.run import (
    INCOMPLETE_NAME,
    LOCK_NAME,
    OutputLockedError,
    RunIdentity,
    lock_output,
)
from sdt_pipeline.pipeline.sample import SampleOutcome
from sdt_pipeline.pipeline.session import analyze_folder, options_from_keywords
from sdt_pipeline.pipeline.status import NEUTRAL_FLAGS, STATUSES, Issue

__all__ = [
    "CACHE_DIR_NAME",
    "CACHE_KEY_HEX",
    "DEFAULT_OUT_NAME",
    "EXCLUDED_FLAGS",
    "FIT_CODE_MODULES",
    "FRAME_CODE_MODULES",
    "INCOMPLETE_NAME",
    "INFORMATIVE_FLAGS",
    "LOCK_NAME",
    "METHODS",
    "NEUTRAL_FLAGS",
    "OVERLAY_MODES",
    "STATUSES",
    "SUMMARY_COLUMNS",
    "AnalyzeOptions",
    "Issue",
    "OutputLockedError",
    "OverlayData",
    "ProgressCallback",
    "RunIdentity",
    "RunPlan",
    "RunResult",
    "SampleOutcome",
    "SamplePlan",
    "__version__",
    "analyze_folder",
    "cache_path",
    "code_fingerprint",
    "lock_output",
    "options_from_keywords",
    "overlay_contours",
    "plan_run",
    "read_table",
    "recording_cache_key",
    "run_plan",
]
