"""The batch analysis behind ``sdt-analyze``: find beads, analyse recordings (cached, in parallel),
aggregate per rpm, fit G0 and Γ, and write every result file atomically.

Two steps, so that usage errors surface before any work is done:

>>> plan = plan_run(video_dir, options=AnalyzeOptions(jobs=2))     # doctest: +SKIP
>>> result = run_plan(plan, progress=lambda what: bar.update())     # doctest: +SKIP

Result layout (``plan.out_dir``, by default ``VIDEO_DIR/sdt_results``)::

    summary.csv                 one row per bead (SUMMARY_COLUMNS)
    <bead>/frames.csv           one row per frame, all recordings
    <bead>/measurements.csv     one row per rpm
    <bead>/fit.json             FitResult.to_dict() (as sdt-fit) + bead, inputs, settings,
                                version, solver
    <bead>/report.html          self-contained report
    <bead>/overlays/<recording>.png
    <bead>/.cache/<recording>.<key>.csv   per-recording frame tables, reused by reruns
    <bead>/.cache/bead.<key>.json         a fitted bead's summary row, written last

Per-recording results are cached under a key that hashes the recording's content, the analysis
settings (the bead's experiment settings and rpm), the package version and the source of the
frame-analysis modules (``FRAME_CODE_MODULES``). A bead whose recordings, settings, options,
model table and fit/report code (``FIT_CODE_MODULES``) are all unchanged keeps its fit and report.
Whether a frame table was computed now or read from the cache, the bead's results are built
from the cache file, so a rerun, an interrupted-then-completed run and a parallel run give
identical files.

Log lines (what was skipped and why, cache use) go to the ``logging`` logger of this module; no
printing here.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import hashlib
import importlib.util
import json
import logging
import math
import multiprocessing
import os
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sdt_pipeline import __version__
from sdt_pipeline.errors import ConfigError, RecordingError, SDTError
from sdt_pipeline.io import atomic_write, atomic_write_bytes, atomic_write_json, atomic_write_text

log = logging.getLogger(__name__)

METHODS = ("forward", "paper")
OVERLAY_MODES = ("all", "best", "none")
DEFAULT_OUT_NAME = "sdt_results"
CACHE_DIR_NAME = ".cache"
# Bumped when the content of a cache file changes meaning, so that old entries are not reused.
CACHE_SCHEMA = 1
# Bytes read at a time while hashing recordings (videos can be large).
HASH_CHUNK_BYTES = 1 << 20
# Hex digits of the SHA-256 kept in cache file names: 80 bits, collisions are not a concern.
CACHE_KEY_HEX = 20
# Points of the dense model curve d(omega) drawn in the report.
MODEL_CURVE_POINTS = 200
# Per-rpm flags (measure.aggregate_recordings) whose shapes are biased, not just less certain:
# saturation pulls the detected edge inward, a second bright object corrupts the outline.
# Such rotation speeds are left out of the fit (and said so); other flags are only reported.
EXCLUDED_FLAGS = ("saturated", "multiple")
# Per-rpm flags that say what the analysis did rather than what is wrong (transient frames were
# dropped, as they should be): shown in the measurements table, not repeated as warnings.
INFORMATIVE_FLAGS = ("transient",)

SUMMARY_COLUMNS = (
    "bead",
    "status",
    "G0_Pa",
    "G0_err_Pa",
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "beta",
    "beta_err",
    "R0_um",
    "n_rpm",
    "method",
    "solver",
    "message",
)

ProgressCallback = Callable[[str], None]


@dataclass(frozen=True)
class AnalyzeOptions:
    """Settings of a batch run (the options of ``sdt-analyze``).

    Attributes
    ----------
    method : {"forward", "paper"}
        Fit method passed to :func:`sdt_pipeline.fit.fit_measurements`.
    overlays : {"all", "best", "none"}
        Overlay every recording, only the most deformed one that entered the fit, or none.
    use_fem : bool
        Use DOLFINx for the predicted contours (and where the fit supports it); ``False`` uses
        the precomputed model table only.
    force : bool
        Ignore (and overwrite) cached results: redo every recording and every fit.
    jobs : int
        Number of processes that analyse recordings (1: in this process).
    config : Path or None
        An ``experiment.toml`` used instead of ``VIDEO_DIR/experiment.toml`` as the shared
        settings (each bead's own file still overrides it).
    """

    method: str = "forward"
    overlays: str = "all"
    use_fem: bool = True
    force: bool = False
    jobs: int = 1
    config: Path | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(
                f"--method: expected one of {', '.join(METHODS)}, got {self.method!r}"
            )
        if self.overlays not in OVERLAY_MODES:
            raise ConfigError(
                f"--overlays: expected one of {', '.join(OVERLAY_MODES)}, got {self.overlays!r}"
            )
        if not isinstance(self.jobs, int) or self.jobs < 1:
            raise ConfigError(f"--jobs: expected a positive integer, got {self.jobs!r}")


@dataclass(frozen=True)
class BeadPlan:
    """One bead to analyse: its folder, settings and recordings, or why it cannot be.

    ``experiment`` is None (and ``error`` says why) when its settings could not be loaded;
    ``problems`` are the recordings left out while listing them (e.g. no rpm), as log lines.
    """

    name: str
    bead_dir: Path
    out_dir: Path
    experiment: Any = None
    recordings: tuple = ()
    error: str | None = None
    problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunPlan:
    """What :func:`run_plan` will do: output folder, beads, options."""

    video_dir: Path
    out_dir: Path
    beads: tuple[BeadPlan, ...]
    options: AnalyzeOptions

    @property
    def n_steps(self) -> int:
        """Units of progress: one per recording plus one per bead (its fit and report)."""
        return sum(len(b.recordings) for b in self.beads) + len(self.beads)


@dataclass(frozen=True)
class BeadOutcome:
    """The result of one bead: ``status`` is ``"fitted"`` or ``"failed"``."""

    name: str
    status: str
    message: str
    row: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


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


# --------------------------------------------------------------------------------------------
# planning


def _is_inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def plan_run(
    video_dir: str | os.PathLike,
    *,
    out_dir: str | os.PathLike | None = None,
    options: AnalyzeOptions | None = None,
) -> RunPlan:
    """Find the beads of ``video_dir``, load their settings and list their recordings.

    A bead whose settings cannot be loaded is kept in the plan with its ``error`` (it will be
    reported as failed); a recording-less bead likewise.

    Parameters
    ----------
    video_dir : path
        A bead folder, or a folder of bead folders (see README).
    out_dir : path, optional
        Where results go; default ``video_dir/sdt_results``.
    options : AnalyzeOptions, optional
        Run settings; defaults when omitted.

    Returns
    -------
    RunPlan

    Raises
    ------
    ConfigError
        ``video_dir`` is not a folder, the output folder cannot be written, the shared
        settings (``options.config`` or ``video_dir/experiment.toml``) are missing or not TOML,
        or no bead's settings load.
    RecordingError
        No bead has a recording with a known rpm.
    """
    from sdt_pipeline import config, recordings

    options = options or AnalyzeOptions()
    video_dir = Path(video_dir)
    if not video_dir.is_dir():
        raise ConfigError(f"{video_dir}: no such folder")
    out = Path(out_dir) if out_dir is not None else video_dir / DEFAULT_OUT_NAME
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    if not os.access(out, os.W_OK):
        raise ConfigError(f"{out}: the output folder is not writable")

    top_dir, shared_file = _shared_settings(video_dir, options)
    bead_dirs = [b for b in recordings.find_beads(video_dir) if not _is_inside(b, out)]
    if not bead_dirs:
        raise RecordingError(f"{video_dir}: no recordings found (in it or in its sub-folders)")
    beads = []
    for bead_dir in bead_dirs:  # VIDEO_DIR itself, or its direct sub-folders
        name = bead_dir.name if bead_dir.resolve() != video_dir.resolve() else video_dir.name
        bead_out = out / name
        try:
            experiment = config.load_experiment(bead_dir, top_dir, shared_file=shared_file)
            scan = recordings.scan_recordings(bead_dir, experiment)
        except SDTError as exc:
            message = str(exc)
            log.warning("%s: cannot be analysed: %s", name, message)
            beads.append(BeadPlan(name, bead_dir, bead_out, error=message))
            continue
        found = tuple(r for r in scan.recordings if not _is_inside(Path(r.path), out))
        problems = tuple(f"skipped: {p}" for p in scan.problems)
        for problem in problems:
            log.warning("%s: %s", name, problem)
        error = None if found else f"{bead_dir}: no recording with a known rpm"
        beads.append(BeadPlan(name, bead_dir, bead_out, experiment, found, error, problems))
    if not any(b.recordings for b in beads):
        # Nothing at all can be analysed: a usage error, not a per-bead failure.
        if all(b.experiment is None for b in beads):
            raise ConfigError(beads[0].error)
        raise RecordingError(next(b.error for b in beads if b.experiment is not None))
    return RunPlan(video_dir, out, tuple(beads), options)


def _shared_settings(video_dir: Path, options: AnalyzeOptions) -> tuple[Path | None, Path | None]:
    """The ``(top_dir, shared_file)`` pair for ``config.load_experiment``, one of them None.

    ``--config`` names the shared file directly; otherwise it is ``video_dir/experiment.toml``
    (if any). A shared file that is not valid TOML is a usage error for the whole run.
    """
    from sdt_pipeline.config import CONFIG_NAME

    if options.config is None:
        shared, top_dir, shared_file = video_dir / CONFIG_NAME, video_dir, None
    else:
        shared = Path(options.config)
        if not shared.is_file():
            raise ConfigError(f"{shared}: --config file not found")
        top_dir, shared_file = None, shared
    if shared.is_file():
        try:
            tomllib.loads(shared.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{shared}: cannot be read ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{shared}: not valid TOML ({exc})") from None
    return top_dir, shared_file


# --------------------------------------------------------------------------------------------
# per-recording analysis and its cache


def _hash_path(digest: Any, path: Path) -> None:
    """Feed the content of a file, or of every file of a folder (sorted by name), to ``digest``."""
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for file in files:
        digest.update(file.relative_to(path).as_posix().encode() if file != path else b"")
        digest.update(b"\0")
        with open(file, "rb") as handle:
            while chunk := handle.read(HASH_CHUNK_BYTES):
                digest.update(chunk)
        digest.update(b"\0")


# The modules whose code a cached result depends on: editing any of them (even without a
# version bump, as in a development checkout) invalidates the cache.
FRAME_CODE_MODULES = (
    "sdt_pipeline.config",
    "sdt_pipeline.recordings",
    "sdt_pipeline.segment",
    "sdt_pipeline.boundary",
    "sdt_pipeline.measure",
)
FIT_CODE_MODULES = (
    "sdt_pipeline.fit",
    "sdt_pipeline.pipeline",
    "sdt_pipeline.overlay",
    "sdt_pipeline.report",
    "solver.table",
    "solver.ab",
)


@functools.cache
def code_fingerprint(modules: tuple[str, ...]) -> str:
    """Hash of the source files of ``modules`` (part of the cache keys)."""
    digest = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        digest.update(name.encode() + b"\0")
        if origin and Path(origin).is_file():
            digest.update(Path(origin).read_bytes())
    return digest.hexdigest()[:CACHE_KEY_HEX]


def _settings_blob(experiment: Any, rpm: float) -> str:
    """The analysis settings that a frame table depends on, as canonical JSON."""
    settings = dataclasses.asdict(experiment)
    # Where the settings came from, and the other recordings' rpm, do not change this table.
    settings.pop("sources", None)
    settings.pop("videos", None)
    return json.dumps(
        {
            "settings": settings,
            "rpm": rpm,
            "version": __version__,
            "code": code_fingerprint(FRAME_CODE_MODULES),
            "schema": CACHE_SCHEMA,
        },
        sort_keys=True,
        default=str,
    )


def recording_cache_key(recording: Any, experiment: Any) -> str:
    """Cache key of one recording: hash of its content, the analysis settings and the version.

    Parameters
    ----------
    recording : recordings.Recording
        With ``path`` (a file or a folder of frames) and ``rpm``.
    experiment : config.Experiment
        The bead's settings.

    Returns
    -------
    str
        Hex digest (``CACHE_KEY_HEX`` digits).
    """
    digest = hashlib.sha256()
    digest.update(_settings_blob(experiment, float(recording.rpm)).encode())
    _hash_path(digest, Path(recording.path))
    return digest.hexdigest()[:CACHE_KEY_HEX]


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def cache_path(bead_out: Path, recording: Any, key: str) -> Path:
    """Where the frame table of ``recording`` under ``key`` is cached."""
    return bead_out / CACHE_DIR_NAME / f"{_safe_name(recording.name)}.{key}.csv"


@dataclass(frozen=True)
class _Task:
    bead: str
    recording: Any
    experiment: Any
    cache_file: Path


def _write_csv(path: Path, df: pd.DataFrame) -> Path:
    return atomic_write(path, lambda p: df.to_csv(p, index=False))


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a CSV written by this module (floats round-trip exactly; flags stay strings)."""
    # pandas >= 3 parses floats round-trip exactly by default (its float_precision is deprecated)
    text_columns = {"recording": str, "flags": str}
    df = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=text_columns)
    if "flags" in df.columns:
        df["flags"] = df["flags"].fillna("")
    return df


def _analyze_task(task: _Task) -> str | None:
    """Analyse one recording and cache its frame table; return None, or why it was skipped.

    Runs in worker processes, so it takes and returns plain picklable data.
    """
    from sdt_pipeline import measure

    try:
        frames = measure.analyze_recording(task.recording, task.experiment)
    except SDTError as exc:
        return str(exc)
    except Exception as exc:  # a batch must survive one odd file; the message says it is a bug
        return (
            f"{task.recording.path}: unexpected {type(exc).__name__} in the frame analysis "
            f"({exc}); please report it"
        )
    _write_csv(task.cache_file, frames)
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


# --------------------------------------------------------------------------------------------
# the run


def run_plan(plan: RunPlan, *, progress: ProgressCallback | None = None) -> RunResult:
    """Analyse, fit and report every bead of ``plan``; write ``summary.csv``.

    Parameters
    ----------
    plan : RunPlan
        From :func:`plan_run`.
    progress : callable, optional
        Called with a short description after each recording and each bead
        (``plan.n_steps`` calls in all).

    Returns
    -------
    RunResult
        One outcome per bead, in plan order, and the summary table.
    """
    options = plan.options
    _remove_stale_temporaries(plan.out_dir)
    tasks: list[_Task] = []
    analyses = {bead.name: _BeadAnalyses() for bead in plan.beads}
    for bead in plan.beads:
        for recording in bead.recordings:
            key = recording_cache_key(recording, bead.experiment)
            path = cache_path(bead.out_dir, recording, key)
            analyses[bead.name].cache_files[recording.name] = path
            if path.is_file() and not options.force:
                log.info("%s: %s: using cached analysis (%s)", bead.name, recording.name, path.name)
                if progress is not None:
                    progress(f"{bead.name}/{recording.name} (cached)")
                continue
            tasks.append(_Task(bead.name, recording, bead.experiment, path))
    outcomes = _run_tasks(tasks, jobs=options.jobs, progress=progress)
    for i, task in enumerate(tasks):
        if outcomes[i] is not None:
            analyses[task.bead].skipped[task.recording.name] = outcomes[i]
            log.warning("%s: skipped %s: %s", task.bead, task.recording.name, outcomes[i])
        else:
            _prune_cache(task.cache_file)

    results = []
    for bead in plan.beads:
        results.append(_finish_bead_cached(bead, analyses[bead.name], options))
        if progress is not None:
            progress(f"{bead.name} fitted" if results[-1].status == "fitted" else bead.name)
    summary = pd.DataFrame([r.row for r in results], columns=list(SUMMARY_COLUMNS))
    summary_path = plan.out_dir / "summary.csv"
    _write_csv(summary_path, summary)
    return RunResult(tuple(results), summary, summary_path)


@dataclass
class _BeadAnalyses:
    """A bead's recording analyses: each recording's cached frame table, by recording name,
    and why the recordings that could not be analysed were skipped (in plan order)."""

    cache_files: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Delete the temporary files that an interrupted run left (``io.atomic_write`` names)."""
    if not out_dir.is_dir():
        return
    for tmp in out_dir.rglob(".*.tmp"):
        log.info("removing %s, left by an interrupted run", tmp)
        tmp.unlink(missing_ok=True)


def _prune_cache(current: Path) -> None:
    """Remove the other cache entries of the same recording (older settings or content)."""
    stem = current.name.rsplit(".", 2)[0]
    for other in current.parent.glob(f"{stem}.*.csv"):
        if other != current and other.name.rsplit(".", 2)[0] == stem:
            other.unlink(missing_ok=True)


def _bead_key(bead: BeadPlan, analyses: _BeadAnalyses, options: AnalyzeOptions) -> str:
    """Key of a bead's results: its recordings' keys, what was skipped, settings, version."""
    parts = {
        "bead_dir": str(bead.bead_dir),
        "recordings": [
            [r.name, analyses.cache_files[r.name].name, analyses.skipped.get(r.name)]
            for r in bead.recordings
        ],
        "problems": list(bead.problems),
        "sources": [str(p) for p in bead.experiment.sources],
        "options": [options.method, options.overlays, options.use_fem],
        "model_table": _table_provenance(),
        "version": __version__,
        "code": code_fingerprint(FIT_CODE_MODULES),
        "schema": CACHE_SCHEMA,
    }
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:CACHE_KEY_HEX]


def _table_provenance() -> dict:
    """Provenance of the shipped model table (a rebuilt table invalidates the fits)."""
    import solver

    return solver.load_table().provenance


def _finish_bead_cached(
    bead: BeadPlan, analyses: _BeadAnalyses, options: AnalyzeOptions
) -> BeadOutcome:
    """:func:`_finish_bead`, or its recorded outcome when nothing it depends on changed.

    A fitted bead's outcome is recorded last (``.cache/bead.<key>.json``), after all its files:
    if a run is interrupted before, the next run redoes the bead.
    """
    if bead.error is not None:
        return _finish_bead(bead, analyses, options)
    key = _bead_key(bead, analyses, options)
    marker = bead.out_dir / CACHE_DIR_NAME / f"bead.{key}.json"
    record = None
    if marker.is_file() and not options.force:
        record = json.loads(marker.read_text(encoding="utf-8"))
        if not all((bead.out_dir / name).is_file() for name in record["files"]):
            record = None  # a result file was removed: redo the bead
    if record is not None:
        log.info("%s: results up to date, fit reused (%s)", bead.name, marker.name)
        row = {k: math.nan if v is None else v for k, v in record["row"].items()}
        return BeadOutcome(bead.name, "fitted", row["message"], row, tuple(record["warnings"]))
    outcome = _finish_bead(bead, analyses, options)
    if outcome.status == "fitted":
        for old in marker.parent.glob("bead.*.json"):
            old.unlink(missing_ok=True)
        files = sorted(
            p.relative_to(bead.out_dir).as_posix()
            for p in bead.out_dir.rglob("*")
            if p.is_file() and CACHE_DIR_NAME not in p.relative_to(bead.out_dir).parts
        )
        record = {"row": outcome.row, "warnings": list(outcome.warnings), "files": files}
        atomic_write_json(marker, record)
    return outcome


def _failed(bead: BeadPlan, message: str, warnings: Sequence[str] = ()) -> BeadOutcome:
    log.error("%s: failed: %s", bead.name, message)
    row = dict.fromkeys(SUMMARY_COLUMNS, math.nan)
    # the summary says why, including the recordings skipped on the way
    full = "; ".join([message, *warnings])
    row.update(bead=bead.name, status="failed", message=full, method="", solver="")
    row["n_rpm"] = 0
    return BeadOutcome(bead.name, "failed", message, row, tuple(warnings))


def _finish_bead(bead: BeadPlan, analyses: _BeadAnalyses, options: AnalyzeOptions) -> BeadOutcome:
    """Aggregate, fit, draw and write everything of one bead."""
    from sdt_pipeline import measure

    if bead.error is not None:
        outcome = _failed(bead, bead.error, bead.problems)
        _write_failure_report(bead, outcome, None)
        return outcome
    warnings = [*bead.problems] + [
        f"skipped {name}: {why}" for name, why in analyses.skipped.items()
    ]
    tables = []
    for recording in bead.recordings:
        if recording.name in analyses.skipped:
            continue
        tables.append(read_table(analyses.cache_files[recording.name]))
    if not tables:
        outcome = _failed(bead, "no recording could be analysed", warnings)
        _write_failure_report(bead, outcome, None)
        return outcome
    frames = pd.concat(tables, ignore_index=True)
    _write_csv(bead.out_dir / "frames.csv", frames)
    try:
        measurements = measure.aggregate_recordings(frames, experiment=bead.experiment)
    except SDTError as exc:
        outcome = _failed(bead, str(exc), warnings)
        _write_failure_report(bead, outcome, None)
        return outcome
    _write_csv(bead.out_dir / "measurements.csv", measurements)
    measurements = read_table(bead.out_dir / "measurements.csv")
    return _fit_and_report(bead, frames, measurements, warnings, options)


def _bead_radius(bead: BeadPlan, measurements: pd.DataFrame) -> tuple[Any, str]:
    """The bead's R0 for the fit (``measure.BeadR0``: radius, error, volume drift, buoyancy
    speed) and a phrase saying where the radius comes from."""
    from sdt_pipeline import measure

    r0 = measure.bead_R0(measurements, experiment=bead.experiment)
    source = {
        "config": "experiment.toml",
        "volume": f"median volume-equivalent radius over {r0.n_rpm} rpm",
    }.get(r0.source, r0.source)
    return r0, source


def _rows_to_fit(measurements: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """The rotation speeds the fit uses, and a warning per speed left out or flagged."""
    warnings = []
    keep = np.isfinite(measurements["aspect_ratio"].to_numpy(float))
    for i, row in measurements.iterrows():
        flags = [f for f in str(row["flags"]).split(";") if f]
        excluded = sorted(set(flags) & set(EXCLUDED_FLAGS))
        label = f"{row['rpm']:g} rpm ({row.get('recording', '')})"
        if not keep[i]:
            warnings.append(f"{label}: no steady frame measured, not fitted")
        elif excluded:
            keep[i] = False
            warnings.append(f"{label}: not fitted ({', '.join(excluded)})")
        elif worrying := [f for f in flags if f not in INFORMATIVE_FLAGS]:
            warnings.append(f"{label}: flagged {', '.join(worrying)}")
    return measurements[keep].reset_index(drop=True), warnings


def _fit_and_report(
    bead: BeadPlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    warnings: list[str],
    options: AnalyzeOptions,
) -> BeadOutcome:
    """Fit G0 and Gamma, then write fit.json, the overlays and report.html of one bead."""
    import solver
    from sdt_pipeline import fit as fitting
    from sdt_pipeline import measure

    sample = bead.experiment.sample
    source = str(bead.out_dir / "measurements.csv")
    to_fit, row_warnings = _rows_to_fit(measurements)
    warnings = [*warnings, *row_warnings]
    try:
        r0, R0_source = _bead_radius(bead, measurements)
        R0_um, R0_err_um = r0.R0_um, r0.R0_err_um
        result = fitting.fit_measurements(
            to_fit,
            R0_um=R0_um,
            R0_err_um=R0_err_um,
            rho_bead_kg_m3=sample.rho_bead_kg_m3,
            rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
            method=options.method,
            aspect_ratio_rel_sys=measure.ASPECT_RATIO_REL_ACCURACY,
            # None: the fit runs its direct DOLFINx check when DOLFINx is there.
            fe_check=None if options.use_fem else False,
            source=source,
        )
    except (SDTError, solver.SolverConvergenceError) as exc:
        outcome = _failed(bead, str(exc), warnings)
        _write_failure_report(bead, outcome, measurements)
        return outcome
    all_warnings = [*warnings, *result.warnings]
    solver_info = _solver_info(result, options)
    atomic_write_json(
        bead.out_dir / "fit.json",
        {
            # the keys of `sdt-fit --format json` (FitResult.to_dict), then what produced them
            **result.to_dict(),
            "bead": bead.name,
            "inputs": {
                "bead_dir": str(bead.bead_dir),
                "recordings": [
                    {"name": r.name, "path": str(r.path), "rpm": float(r.rpm)}
                    for r in bead.recordings
                ],
                "skipped": [w for w in warnings if w.startswith("skipped")],
                "experiment": _experiment_dict(bead.experiment),
                "R0_um": R0_um,
                "R0_err_um": R0_err_um,
                "R0_source": R0_source,
                # the volume check: relative spread (max - min over median) of R0 over the rpms
                "R0_spread_rel": r0.spread_rel,
                "omega_buoyancy_negligible_rad_s": r0.omega_buoyancy_rad_s,
            },
            "settings": {
                "method": options.method,
                "overlays": options.overlays,
                "use_fem": options.use_fem,
            },
            "version": __version__,
            "solver": solver_info,
        },
    )
    table = measurements.copy()
    table["used_in_fit"] = _used_in_fit(measurements, result)
    overlays = _write_overlays(bead, frames, table, result, options, all_warnings)
    row = _summary_row(bead, result, R0_um, solver_info, all_warnings)
    _write_report(bead, table, result, overlays, all_warnings, r0, R0_source, solver_info)
    log.info(
        "%s: G0 = %.4g ± %.2g Pa, Gamma = %.4g ± %.2g mN/m",
        bead.name,
        result.G0_Pa,
        result.G0_err_Pa,
        result.Gamma_mN_m,
        result.Gamma_err_mN_m,
    )
    return BeadOutcome(bead.name, "fitted", row["message"], row, tuple(all_warnings))


def _experiment_dict(experiment: Any) -> dict:
    settings = dataclasses.asdict(experiment)
    settings["sources"] = [str(p) for p in experiment.sources]
    return settings


def _solver_info(result: Any, options: AnalyzeOptions) -> dict:
    """Which forward model produced the fit and the contours."""
    import solver

    table = solver.load_table()
    info: dict[str, Any] = {
        "model": "FE model table"
        if result.method == "forward"
        else "a(beta) sqrt(alpha) + b(beta)",
        "coefficients": result.coefficients,
        "table_provenance": table.provenance,
        "fem_requested": options.use_fem,
        "fe_check": result.fe_check is not None,
    }
    if result.fe_check is not None:
        info["fe_check_mesh"] = result.fe_check.mesh
        info["fe_check_max_abs_diff"] = result.fe_check.max_abs_diff
    return info


def _solver_label(solver_info: dict) -> str:
    if solver_info["fe_check"]:
        return f"FE table + DOLFINx check ({solver_info['fe_check_mesh']} mesh)"
    return "FE table" if solver_info["model"] == "FE model table" else solver_info["model"]


def _summary_row(
    bead: BeadPlan, result: Any, R0_um: float, solver_info: dict, warnings: Sequence[str]
) -> dict:
    return {
        "bead": bead.name,
        "status": "fitted",
        "G0_Pa": result.G0_Pa,
        "G0_err_Pa": result.G0_err_Pa,
        "Gamma_mN_m": result.Gamma_mN_m,
        "Gamma_err_mN_m": result.Gamma_err_mN_m,
        "beta": result.beta,
        "beta_err": result.beta_err,
        "R0_um": R0_um,
        "n_rpm": int(result.n_used),
        "method": result.method,
        "solver": _solver_label(solver_info),
        "message": "; ".join(warnings),
    }


def _model_curves(measurements: pd.DataFrame, result: Any, R0_um: float, label: str):
    """The fitted model on a dense omega grid and at the data (report.ModelCurves)."""
    import solver
    from sdt_pipeline import report

    omega = measurements["omega_rad_s"].to_numpy(float)
    used_omega = result.omega_rad_s[result.used] if result.used.any() else omega
    lo, hi = (
        (omega.min(), omega.max())
        if result.method == "forward"
        else (
            used_omega.min(),
            used_omega.max(),
        )
    )
    span = hi - lo if hi > lo else hi
    grid = np.linspace(max(lo - 0.05 * span, 0.0), hi + 0.05 * span, MODEL_CURVE_POINTS)
    if grid[0] == 0.0:
        grid = grid[1:]
    coefficients = result.coefficients if result.method == "paper" else "fe"
    ab = solver.ab_coefficients(coefficients if coefficients in ("fe", "paper") else "fe")
    a, b = float(ab.a(result.beta)), float(ab.b(result.beta))
    d_grid = result.predict_aspect_ratio(grid)
    return report.ModelCurves(
        omega_rad_s=grid,
        aspect_ratio=d_grid,
        aspect_ratio_at_data=result.predict_aspect_ratio(omega),
        collapse_at_data=a * np.sqrt(result.alpha_at(omega)) + b,
        collapse_curve_x=a * np.sqrt(result.alpha_at(grid)) + b,
        collapse_curve_d=d_grid,
        label=label,
        R0_um=R0_um,
    )


def _representative_frame(frames: pd.DataFrame) -> pd.Series | None:
    """The steady, usable frame whose aspect ratio is closest to the recording's median."""
    good = frames[frames["steady"].astype(bool) & frames["usable"].astype(bool)]
    if good.empty:
        good = frames[frames["usable"].astype(bool)]
    if good.empty:
        return None
    d = good["aspect_ratio"].to_numpy(float)
    # stable argmin: the earliest of equally typical frames
    return good.iloc[int(np.argmin(np.abs(d - np.median(d))))]


def _read_frame(path: Path, index: int) -> np.ndarray:
    from sdt_pipeline.recordings import read_frames

    for i, frame in enumerate(read_frames(path, native=True)):
        if i == index:
            return frame
    raise RecordingError(f"{path}: frame {index} not found on rereading")


def _closed_outline(points_rc: np.ndarray) -> np.ndarray | None:
    """Edge points ordered by angle around their mean and closed, for drawing; None if < 3."""
    if len(points_rc) < 3:
        return None
    centre = points_rc.mean(axis=0)
    order = np.argsort(np.arctan2(points_rc[:, 0] - centre[0], points_rc[:, 1] - centre[1]))
    return np.vstack([points_rc[order], points_rc[order][:1]])


def _overlay_recordings(bead: BeadPlan, measurements: pd.DataFrame, options: AnalyzeOptions):
    """The recordings to overlay: all measured ones, or the most deformed fitted one."""
    measured = {str(r) for r in measurements["recording"]}
    chosen = [r for r in bead.recordings if r.name in measured]
    if options.overlays == "none" or not chosen:
        return []
    if options.overlays == "best":
        fitted = measurements[measurements["used_in_fit"]]
        if fitted.empty:
            fitted = measurements
        best = str(fitted.loc[fitted["aspect_ratio"].idxmax(), "recording"])
        chosen = [r for r in chosen if r.name == best]
    return chosen


@dataclass(frozen=True, eq=False)
class OverlayData:
    """What an overlay shows: one frame, the detected and the predicted contours.

    Attributes
    ----------
    image : ndarray
        The frame, ``(row, col)``, float64.
    frame : int
        Its index in the recording.
    detected_px_rc : ndarray or None
        The edge points the frame's measurement used (:func:`sdt_pipeline.measure.frame_edges`)
        ordered around the bead, closed, ``(N + 1, 2)`` (row, col) px; None below 3 points.
    predicted_px_rc : ndarray
        The fitted model's contour at the recording's ω, centred on the frame's bead centroid
        along its axis, ``(M, 2)`` (row, col) px.
    aspect_ratio, aspect_ratio_model : float
        d of this frame and of the model at the recording's ω.
    """

    image: np.ndarray
    frame: int
    detected_px_rc: np.ndarray | None
    predicted_px_rc: np.ndarray
    aspect_ratio: float
    aspect_ratio_model: float


def overlay_contours(
    recording: Any,
    frames: pd.DataFrame,
    result: Any,
    optics: Any,
    *,
    capillary_diameter_mm: float | None = None,
) -> OverlayData | None:
    """The representative steady frame of a recording with its detected and predicted contours.

    Parameters
    ----------
    recording : recordings.Recording
    frames : DataFrame
        The recording's rows of the frame table (``measure.FRAME_COLUMNS``).
    result : fit.FitResult
        The bead's fit (its ``predicted_contour_rz_um``: the FE check's contour when it ran at
        this ω, else the model table's).
    optics : config.Optics
    capillary_diameter_mm : float, keyword-only, optional
        The ``[sample]`` value the recording was measured with: the detected edge is that of
        :func:`sdt_pipeline.measure.frame_edges` with the frame's arguments of the analysis.

    Returns
    -------
    OverlayData or None
        None when no frame of the recording was usable.

    Raises
    ------
    RecordingError
        The frame cannot be read again.
    """
    from sdt_pipeline import measure, overlay

    frame = _representative_frame(frames)
    if frame is None:
        return None
    index = int(frame["frame"])
    native = _read_frame(Path(recording.path), index)
    edges = measure.frame_edges(
        native,
        optics=optics,
        capillary_diameter_mm=capillary_diameter_mm,
        **measure.frame_wall_options(frame),
    )
    image = np.asarray(native, dtype=float)
    R0_um = 1e6 * result.R0_m
    omega = float(recording.omega_rad_s)
    predicted = overlay.model_contour_px_rc(
        np.asarray(result.predicted_contour_rz_um(omega)) / R0_um,
        R0_um=R0_um,
        pixel_size_um=optics.pixel_size_um,
        refractive_index=optics.refractive_index,
        center_px_rc=(float(frame["centroid_row_px"]), float(frame["centroid_col_px"])),
        axis_angle_rad=float(np.radians(frame["axis_angle_deg"])),
    )
    return OverlayData(
        image=image,
        frame=index,
        detected_px_rc=_closed_outline(edges),
        predicted_px_rc=predicted,
        aspect_ratio=float(frame["aspect_ratio"]),
        aspect_ratio_model=float(result.predict_aspect_ratio(omega)),
    )


def _write_overlays(
    bead: BeadPlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    result: Any,
    options: AnalyzeOptions,
    warnings: list[str],
) -> list[tuple[str, bytes]]:
    """Draw and write ``overlays/<recording>.png``; return (name, PNG) pairs for the report."""
    from sdt_pipeline import overlay

    optics = bead.experiment.optics
    pngs = []
    written: set[str] = set()
    for recording in _overlay_recordings(bead, measurements, options):
        rows = frames[frames["recording"].astype(str) == recording.name]
        try:
            data = overlay_contours(
                recording,
                rows,
                result,
                optics,
                capillary_diameter_mm=bead.experiment.sample.capillary_diameter_mm,
            )
        except SDTError as exc:
            data, why = None, str(exc)
        else:
            why = "no usable frame"
        if data is None:
            warnings.append(f"overlay of {recording.name} not drawn: {why}")
            log.warning("%s: overlay of %s not drawn: %s", bead.name, recording.name, why)
            continue
        png = overlay.render_overlay_png(
            data.image,
            detected_px_rc=data.detected_px_rc,
            predicted_px_rc=data.predicted_px_rc,
            pixel_size_um=optics.pixel_size_um,
            title=(
                f"{bead.name}, {recording.name}: {recording.rpm:g} rpm, frame {data.frame}; "
                f"d = {data.aspect_ratio:.3f} measured, {data.aspect_ratio_model:.3f} model"
            ),
        )
        path = atomic_write_bytes(
            bead.out_dir / "overlays" / f"{_safe_name(recording.name)}.png", png
        )
        written.add(path.name)
        pngs.append((recording.name, png))
    # overlays of an earlier run with other settings or recordings would contradict the report
    folder = bead.out_dir / "overlays"
    if folder.is_dir():
        for old in folder.glob("*.png"):
            if old.name not in written:
                old.unlink()
    return pngs


def _write_report(
    bead: BeadPlan,
    measurements: pd.DataFrame,
    result: Any,
    overlays: Sequence[tuple[str, bytes]],
    warnings: Sequence[str],
    r0: Any,
    R0_source: str,
    solver_info: dict,
) -> None:
    from sdt_pipeline import report

    R0_um = r0.R0_um

    label = f"fit ({result.method}, {_solver_label(solver_info)})"
    sample = bead.experiment.sample
    headline = (
        ("G0", f"{result.G0_Pa:.4g} ± {result.G0_err_Pa:.2g} Pa"),
        ("Γ", f"{result.Gamma_mN_m:.4g} ± {result.Gamma_err_mN_m:.2g} mN/m"),
        ("β = Γ/(G0 R0)", f"{result.beta:.3g} ± {result.beta_err:.2g}"),
    )
    details = (
        ("G0 errors", f"stat {result.G0_stat_err_Pa:.2g} Pa, sys {result.G0_sys_err_Pa:.2g} Pa"),
        (
            "Γ errors",
            f"stat {1e3 * result.Gamma_stat_err_N_m:.2g} mN/m, "
            f"sys {1e3 * result.Gamma_sys_err_N_m:.2g} mN/m",
        ),
        ("correlation(G0, Γ)", f"{result.correlation:+.3f} (statistical)"),
        ("method", f"{result.method} ({result.coefficients})"),
        ("model", _solver_label(solver_info)),
        ("R0", f"{R0_um:.1f} ± {1e6 * result.R0_err_m:.2g} µm ({R0_source})"),
        (
            "volume check",
            f"R0 from the volume varies by {100 * r0.spread_rel:.2g} % across the rpms"
            if math.isfinite(r0.spread_rel)
            else "R0 from the volume not measured",
        ),
        (
            "buoyancy",
            f"negligible above ω = {r0.omega_buoyancy_rad_s:.0f} rad/s "
            f"({60 * r0.omega_buoyancy_rad_s / (2 * math.pi):.0f} rpm)",
        ),
        ("ρ bead, ρ fluid", f"{sample.rho_bead_kg_m3:g}, {sample.rho_fluid_kg_m3:g} kg/m³"),
        (
            "optics",
            f"{bead.experiment.optics.pixel_size_um:g} µm/px, "
            f"n = {bead.experiment.optics.refractive_index:g}, axis {bead.experiment.optics.axis}",
        ),
        ("points used", f"{result.n_used} of {result.n_points}"),
        ("χ²/dof", f"{result.chi2:.3g} / {result.dof} = {result.reduced_chi2:.3g}"),
        ("settings", ", ".join(str(p) for p in bead.experiment.sources)),
        ("sdt-pipeline", __version__),
    )
    page = report.render_html(
        report.BeadReport(
            bead=bead.name,
            status="fitted",
            headline=headline,
            details=details,
            warnings=tuple(warnings),
            measurements=measurements,
            model=_model_curves(measurements, result, R0_um, label),
            overlays=tuple(overlays),
            fit_text=result.report(),
            footer=_FOOTER,
        )
    )
    atomic_write_text(bead.out_dir / "report.html", page)


_FOOTER = (
    f"sdt-pipeline {__version__}. Method of A. Carbonaro et al., Spinning elastic beads: a route "
    "for simultaneous measurements of shear modulus and interfacial energy of soft materials."
)


def _used_in_fit(measurements: pd.DataFrame, result: Any) -> np.ndarray:
    """For each measurement row: did it enter the fit (matched on omega)?"""
    omega = measurements["omega_rad_s"].to_numpy(float)
    used = np.zeros(len(omega), dtype=bool)
    for w, u in zip(result.omega_rad_s, result.used, strict=True):
        used |= np.isclose(omega, w, rtol=1e-12, atol=0.0) & bool(u)
    return used


def _write_failure_report(bead: BeadPlan, outcome: BeadOutcome, measurements) -> None:
    from sdt_pipeline import report

    page = report.render_html(
        report.BeadReport(
            bead=bead.name,
            status="failed",
            headline=(("error", outcome.message),),
            warnings=outcome.warnings,
            measurements=measurements,
            footer=_FOOTER,
        )
    )
    atomic_write_text(bead.out_dir / "report.html", page)


__all__ = [
    "AnalyzeOptions",
    "BeadOutcome",
    "BeadPlan",
    "OverlayData",
    "RunPlan",
    "RunResult",
    "cache_path",
    "overlay_contours",
    "plan_run",
    "read_table",
    "recording_cache_key",
    "run_plan",
]
