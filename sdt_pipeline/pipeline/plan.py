"""Planning a run: the options, the beads of a video folder and their recordings.

Everything that can be wrong with the command line or the settings is found here, before any
recording is analysed (:func:`plan_run` raises; a bead whose own settings fail stays in the
plan with its ``error``).
"""

from __future__ import annotations

import logging
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.config import CONFIG_NAME, Experiment, declared_kind, load_experiment
from sdt_pipeline.errors import ConfigError, FitInputError, RecordingError, RunLogError, SDTError
from sdt_pipeline.figures import DEFAULT_FIGURE_FORMATS, parse_figure_formats
from sdt_pipeline.fit import DEFAULT_METHOD, LAW_CHOICES, METHODS
from sdt_pipeline.fit.law_options import check_law_options
from sdt_pipeline.recordings import (
    IMAGE_SUFFIXES,
    Recording,
    duplicate_rpms,
    scan_recordings,
    search_beads,
)

__all__ = [
    "DEFAULT_OUT_NAME",
    "OVERLAY_MODES",
    "AnalyzeOptions",
    "RunPlan",
    "SamplePlan",
    "bead_law_options",
    "check_video_dir",
    "plan_run",
]

log = logging.getLogger(__name__)

OVERLAY_MODES = ("all", "best", "none")
DEFAULT_OUT_NAME = "sdt_results"


@dataclass(frozen=True)
class AnalyzeOptions:
    """Settings of a batch run (the options of ``sdt-analyze``).

    Attributes
    ----------
    method : str
        Fit method passed to :func:`sdt_pipeline.fit.fit_measurements`: a name of the
        registry :data:`sdt_pipeline.fit.METHODS` (default ``DEFAULT_METHOD``, "forward").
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
    law : str or None
        The strain-energy law of every bead (``sdt-analyze --law``: a name of
        :data:`sdt_pipeline.fit.LAW_CHOICES`); None: each bead's ``[model] law``, else the
        fit's default (neo-Hookean).
    law_params : dict
        Fixed law parameters with ``law`` (``--law-param``).
    figures : tuple of str
        The formats each report's figures are also written in, as
        ``<sample>/figures/<name>.<format>`` (``--figures``: a subset of
        :data:`sdt_pipeline.figures.FIGURE_FORMATS`; empty: no files). A string
        (``"png,svg"``, ``"none"``) is accepted and parsed.

    Raises
    ------
    ConfigError
        An option out of its range (the message names the attribute).
    """

    method: str = DEFAULT_METHOD
    overlays: str = "all"
    use_fem: bool = True
    force: bool = False
    jobs: int = 1
    config: Path | None = None
    law: str | None = None
    law_params: dict[str, float] = field(default_factory=dict)
    figures: tuple[str, ...] = DEFAULT_FIGURE_FORMATS

    def __post_init__(self) -> None:
        object.__setattr__(self, "figures", parse_figure_formats(self.figures))
        if self.method not in METHODS:
            raise ConfigError(f"method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if self.overlays not in OVERLAY_MODES:
            raise ConfigError(
                f"overlays: expected one of {', '.join(OVERLAY_MODES)}, got {self.overlays!r}"
            )
        if not isinstance(self.jobs, int) or self.jobs < 1:
            raise ConfigError(f"jobs: expected a positive integer, got {self.jobs!r}")
        if self.law is not None and self.law not in LAW_CHOICES:
            raise ConfigError(f"law: expected one of {', '.join(LAW_CHOICES)}, got {self.law!r}")
        if self.law_params and self.law is None:
            raise ConfigError("law_params: needs law (the law the parameters belong to)")
        try:  # every parameter the law's and in its table, before any work (not per bead)
            check_law_options(self.law, self.law_params, method=self.method, model=None)
        except FitInputError as exc:
            raise ConfigError(str(exc)) from None


def bead_law_options(bead: SamplePlan, options: AnalyzeOptions) -> dict:
    """The fit's ``law``/``law_params`` for a bead: ``--law`` (with its ``--law-param``), else
    the bead's ``[model]``; none when neither says (the fit's default, neo-Hookean)."""
    model = bead.experiment.model
    if options.law:
        law, params = options.law, options.law_params
    else:
        law, params = model.law, model.law_params
    return {"law": law, "law_params": dict(params)} if law is not None else {}


@dataclass(frozen=True)
class SamplePlan:
    """One bead to analyse: its folder, settings and recordings, or why it cannot be.

    ``experiment`` is None (and ``error`` says why) when its settings could not be loaded;
    ``problems`` are the recordings left out while listing them (e.g. no rpm), as log lines,
    ``unmatched`` the settings entries that match no recording (``[videos]``, ``exclude``:
    the message and its few words); ``declared_kind`` the kind settings that did not load
    declare (:func:`~sdt_pipeline.config.declared_kind`);
    ``skip_reason`` says why a bead with nothing to analyse (every recording excluded by its
    settings, nothing else wrong) is skipped; ``failed`` marks a bead whose recordings all
    failed on a bad instrument log (``error`` is the log's error): a sample that fails (its
    row in ``summary.csv``, exit 1), not a usage error.
    """

    name: str
    bead_dir: Path
    out_dir: Path
    experiment: Experiment | None = None
    recordings: tuple[Recording, ...] = ()
    error: str | None = None
    problems: tuple[str, ...] = ()
    skip_reason: str | None = None
    unmatched: tuple[tuple[str, str], ...] = ()
    declared_kind: str = ""
    failed: bool = False

    @property
    def kind(self) -> str:
        """``"bead"`` or ``"drop"``: its settings' ``[sample] kind`` (as far as they could be
        read when they did not load; empty when not even that)."""
        return self.experiment.kind if self.experiment is not None else self.declared_kind


@dataclass(frozen=True)
class RunPlan:
    """What :func:`~sdt_pipeline.pipeline.run_plan` will do: output folder, beads, options."""

    video_dir: Path
    out_dir: Path
    samples: tuple[SamplePlan, ...]
    options: AnalyzeOptions

    @property
    def n_steps(self) -> int:
        """Units of progress: one per recording plus one per bead (its fit and report)."""
        return sum(len(b.recordings) for b in self.samples) + len(self.samples)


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
        ``video_dir`` is not a folder (missing, or a file), the output folder cannot be
        written, the shared
        settings (``options.config`` or ``video_dir/experiment.toml``) are missing or not TOML,
        or no bead's settings load.
    RecordingError
        No bead has a recording with a known rpm.
    """
    options = options or AnalyzeOptions()
    video_dir = check_video_dir(video_dir)
    out = Path(out_dir) if out_dir is not None else video_dir / DEFAULT_OUT_NAME
    if (frames := _frame_folder_around(out, video_dir)) is not None:
        raise ConfigError(
            f"{out}: the output folder is inside {frames}, a folder of frames (that recording"
            " would be left out); choose an output folder outside the recordings (--out)"
        )
    _make_output_folder(out)
    top_dir, shared_file = _shared_settings(video_dir, options)
    search = search_beads(video_dir, shared_file)
    if search.note:
        log.warning("%s", search.note)
    for path, why in search.ignored:
        log.info("ignored: %s: %s", path, why)
    bead_dirs = [b for b in search.beads if not _is_inside(b, out)]
    if not bead_dirs:
        raise RecordingError(f"{video_dir}: no recordings found (in it or in its sub-folders)")
    beads = []
    for bead_dir in bead_dirs:  # VIDEO_DIR itself, or its direct sub-folders
        name = bead_dir.name if bead_dir.resolve() != video_dir.resolve() else video_dir.name
        beads.append(_plan_bead(name, bead_dir, out, top_dir, shared_file))
    if not any(b.recordings or b.skip_reason or b.failed for b in beads):
        # Nothing at all can be analysed: a usage error, not a per-bead failure.
        if all(b.experiment is None for b in beads):
            raise ConfigError(beads[0].error)
        raise RecordingError(next(b.error for b in beads if b.experiment is not None))
    return RunPlan(video_dir, out, tuple(beads), options)


def check_video_dir(video_dir: str | os.PathLike) -> Path:
    """``video_dir`` as a Path; :class:`ConfigError` when it is missing or a file."""
    video_dir = Path(video_dir)
    if video_dir.exists() and not video_dir.is_dir():
        raise ConfigError(
            f"{video_dir}: is a file, not a folder; give the bead folder that holds the "
            f"recordings ({video_dir.parent}) or a folder of bead folders"
        )
    if not video_dir.is_dir():
        raise ConfigError(f"{video_dir}: no such folder")
    return video_dir


def _frame_folder_around(out: Path, video_dir: Path) -> Path | None:
    """The folder of frames (one holding images) below ``video_dir`` that ``out`` would be
    in, if any."""
    try:
        parts = out.resolve().relative_to(video_dir.resolve()).parts
    except ValueError:
        return None
    folder = video_dir.resolve()
    for part in parts:
        folder = folder / part
        if folder.is_dir() and any(
            p.suffix.lower() in IMAGE_SUFFIXES for p in folder.iterdir() if p.is_file()
        ):
            return folder
    return None


def _is_inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def _make_output_folder(out: Path) -> None:
    """Create ``out`` (and its parents); a usage error when it cannot be created or written."""
    if out.exists() and not out.is_dir():
        raise ConfigError(
            f"{out}: is a file, not a folder; give the output folder (--out) another name"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    if not os.access(out, os.W_OK):
        raise ConfigError(f"{out}: the output folder is not writable")


def _plan_bead(
    name: str, bead_dir: Path, out: Path, top_dir: Path | None, shared_file: Path | None
) -> SamplePlan:
    """One bead's settings and recordings (results folders under ``out`` left out)."""
    bead_out = out / name
    try:
        experiment = load_experiment(bead_dir, top_dir, shared_file=shared_file)
        scan = scan_recordings(bead_dir, experiment)
    except SDTError as exc:  # the bead fails with it (said once, by its outcome)
        kind = declared_kind(bead_dir, top_dir, shared_file=shared_file) or ""
        return SamplePlan(name, bead_dir, bead_out, error=str(exc), declared_kind=kind)
    found = tuple(r for r in scan.recordings if not _is_inside(Path(r.path), out))
    bad_logs = [p for p in scan.left_out if isinstance(p, RunLogError)]
    if not found and bad_logs:  # the run's log is the error (said once, by its outcome)
        error = "; ".join(str(p) for p in bad_logs)
        others = tuple(f"skipped: {p}" for p in scan.left_out if p not in bad_logs)
        return SamplePlan(name, bead_dir, bead_out, experiment, (), error, others, failed=True)
    problems = tuple(f"skipped: {p}" for p in scan.left_out)
    unmatched = tuple((u.message, u.short) for u in scan.unmatched)
    for problem in (*problems, *(text for text, _ in unmatched)):
        log.warning("%s: %s", name, problem)
    for group in duplicate_rpms(found):  # as --list says: a speed typed twice?
        names = ", ".join(f"{r.name} (from {r.rpm_source})" for r in group)
        log.warning(
            "%s: %g rpm claimed by %s: each is fitted as a point at that speed; check their rpm",
            name,
            group[0].rpm,
            names,
        )
    if found or problems or unmatched:
        error = None if found else f"{bead_dir}: no recording with a known rpm"
        return SamplePlan(
            name, bead_dir, bead_out, experiment, found, error, problems, unmatched=unmatched
        )
    reason = f"{bead_dir}: no recording left to analyse (its settings exclude them all)"
    return SamplePlan(name, bead_dir, bead_out, experiment, skip_reason=reason)


def _shared_settings(video_dir: Path, options: AnalyzeOptions) -> tuple[Path | None, Path | None]:
    """The ``(top_dir, shared_file)`` pair for ``config.load_experiment``, one of them None.

    ``options.config`` names the shared file directly; otherwise it is
    ``video_dir/experiment.toml`` (if any). A shared file that is not valid TOML is a usage
    error for the whole run.
    """
    if options.config is None:
        shared, top_dir, shared_file = video_dir / CONFIG_NAME, video_dir, None
    else:
        shared = Path(options.config)
        if not shared.is_file():
            raise ConfigError(f"{shared}: shared settings file not found")
        top_dir, shared_file = None, shared
    if shared.is_file():
        try:
            tomllib.loads(shared.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{shared}: cannot be read ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{shared}: not valid TOML ({exc})") from None
    return top_dir, shared_file
