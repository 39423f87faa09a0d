"""What a cached result depends on: hashes of recordings, settings and code; cache file names.

Two kinds of entries live in ``<out>/<bead>/.cache/``:

- ``<recording>.<key>.csv``: a recording's frame table, keyed by :func:`recording_cache_key`
  (the recording's content, the analysis settings, the version, the frame-analysis code);
- ``bead.<key>.json``: a fitted bead's summary row and file list, keyed by :func:`sample_key`
  (its recordings' keys, the options, the model table, the fit and report code). It is
  written last, so a bead interrupted before is redone.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import solver
from sdt_pipeline import __version__
from sdt_pipeline.config import Experiment
from sdt_pipeline.forked import usable_cores
from sdt_pipeline.io import atomic_write_json
from sdt_pipeline.kinds import finish_modules, frame_modules
from sdt_pipeline.pipeline.code_graph import reached_modules
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan, bead_law_options
from sdt_pipeline.recordings import Recording
from sdt_pipeline.recordings.mjpeg import decoder_versions
from solver.law_grids import LAW_GRIDS

__all__ = [
    "CACHE_DIR_NAME",
    "CACHE_KEY_HEX",
    "FIT_CODE_MODULES",
    "FRAME_CODE_MODULES",
    "SampleAnalyses",
    "cache_path",
    "code_fingerprint",
    "content_digest",
    "content_digests",
    "frame_settings_key",
    "recording_cache_key",
    "sample_key",
]

CACHE_DIR_NAME = ".cache"
# Bumped when the content of a cache file changes meaning, so that old entries are not reused.
CACHE_SCHEMA = 1
# Bytes read at a time while hashing recordings (videos can be large).
HASH_CHUNK_BYTES = 1 << 20
# Hex digits of the SHA-256 kept in cache file names: 80 bits, collisions are not a concern.
CACHE_KEY_HEX = 20

# Where each stage's code starts: a cached result depends on every module these import,
# transitively, in sdt_pipeline and solver (read from the source by code_graph.reached_modules,
# lazy imports inside functions included), so that editing any of it (even without a version
# bump, as in a development checkout) invalidates the cache. A package named here stands for
# all its modules; a name that does not exist is hashed as absent (a test checks they exist).
# The frame stage: what a worker runs to measure a recording (the spans, each kind's frame
# steps: sdt_pipeline.kinds) and to finish its table; a drop's per-frame Young-Laplace fit
# reaches solver.drop through them.
FRAME_CODE_MODULES = tuple(dict.fromkeys(("sdt_pipeline.measure.spans", *frame_modules())))
# The fit stage: a sample's finish and each kind's steps (aggregation, fit, checks, overlays,
# report, fit.json), the model table's code and the DOLFINx check (fem, problem, mesh, laws).
FIT_CODE_MODULES = ("sdt_pipeline.pipeline.sample", *finish_modules())


@functools.cache
def code_fingerprint(modules: tuple[str, ...], root: Path | None = None) -> str:
    """Hash of the source of ``modules`` and of every module they import (part of the cache
    keys).

    Parameters
    ----------
    modules : tuple of str
        Importable names of modules or packages (all their modules) where the code starts;
        what they import is followed within ``sdt_pipeline``, ``solver`` and their own
        top-level package (:func:`~sdt_pipeline.pipeline.code_graph.reached_modules`). Names
        that cannot be found add only their name.
    root : Path, optional
        The folder that holds the packages (a copy of the source tree); by default where
        Python finds them.

    Returns
    -------
    str
        Hex digest (``CACHE_KEY_HEX`` digits).
    """
    digest = hashlib.sha256()
    for name in modules:
        digest.update(name.encode() + b"\0")
    for name, path in reached_modules(modules, root).items():
        digest.update(name.encode() + b"\0" + path.name.encode() + b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:CACHE_KEY_HEX]


def _path_chunks(path: Path) -> Iterator[bytes]:
    """The content of a file, or of every file of a folder (sorted by name), with their names."""
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for file in files:
        yield file.relative_to(path).as_posix().encode() if file != path else b""
        yield b"\0"
        with open(file, "rb") as handle:
            while chunk := handle.read(HASH_CHUNK_BYTES):
                yield chunk
        yield b"\0"


def _settings_blob(experiment: Experiment, rpm: float) -> str:
    """The analysis settings that a frame table depends on, as canonical JSON."""
    settings = dataclasses.asdict(experiment)
    # Where the settings came from, and the other recordings' rpm, do not change this table.
    settings.pop("sources", None)
    settings.pop("videos", None)
    settings.pop("model", None)  # the fit's law: not the frames'
    settings.pop("runs", None)  # where runs' logs are: a segment's log values are in its key
    return json.dumps(
        {
            "settings": settings,
            "rpm": rpm,
            "version": __version__,
            "code": code_fingerprint(FRAME_CODE_MODULES),
            "decoders": decoder_versions(),  # another build may decode other pixels
            "schema": CACHE_SCHEMA,
        },
        sort_keys=True,
        default=str,
    )


def frame_settings_key(experiment: Experiment, rpm: float) -> str:
    """Hash of what a recording's frame rows depend on besides its images (the analysis
    settings, the rpm, the version, the frame-analysis code): the part of
    :func:`recording_cache_key` that its content leaves out."""
    blob = _settings_blob(experiment, float(rpm)).encode()
    return hashlib.sha256(blob).hexdigest()[:CACHE_KEY_HEX]


def content_digest(path: Path) -> str:
    """The SHA-256 (hex) of a recording's file, or of every file of its folder of frames (with
    their names): the part of :func:`recording_cache_key` that its images make."""
    digest = hashlib.sha256()
    for chunk in _path_chunks(Path(path)):
        digest.update(chunk)
    return digest.hexdigest()


def content_digests(paths: Iterable[Path]) -> dict[Path, str]:
    """:func:`content_digest` of each distinct path of ``paths``, each read once (a run's
    segments share their recording's file), two or more at a time on the cores this process may
    use (hashing and reading release the GIL; the planning hashes every recording before the
    first frame is measured: ~0.3 s for 400 MB here)."""
    distinct = list(dict.fromkeys(Path(p) for p in paths))
    workers = min(len(distinct), usable_cores())
    if workers <= 1:
        return {p: content_digest(p) for p in distinct}
    with ThreadPoolExecutor(workers, thread_name_prefix="sdt-hash") as pool:
        return dict(zip(distinct, pool.map(content_digest, distinct), strict=True))


def recording_cache_key(
    recording: Recording, experiment: Experiment, *, content: str | None = None
) -> str:
    """Cache key of one recording: hash of its content, the analysis settings and the version.

    Parameters
    ----------
    recording : recordings.Recording
        With ``path`` (a file or a folder of frames) and ``rpm``.
    experiment : config.Experiment
        The bead's settings.
    content : str, optional
        :func:`content_digest` of ``recording.path``, when known (read here otherwise).

    Returns
    -------
    str
        Hex digest (``CACHE_KEY_HEX`` digits).
    """
    digest = hashlib.sha256()
    digest.update(_settings_blob(experiment, float(recording.rpm)).encode())
    digest.update((content or content_digest(Path(recording.path))).encode())
    if recording.run is not None:  # a run's segment: its slice, speed and log's values
        # (not the log's file name: a copied or moved folder keeps its frame tables)
        log = dataclasses.replace(recording.run.log, source="")
        digest.update(repr(dataclasses.replace(recording.run, log=log)).encode())
    return digest.hexdigest()[:CACHE_KEY_HEX]


def safe_name(name: str) -> str:
    """``name`` with every character but letters, digits and ``-_.`` replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def cache_path(bead_out: Path, recording: Recording, key: str) -> Path:
    """Where the frame table of ``recording`` under ``key`` is cached."""
    return bead_out / CACHE_DIR_NAME / f"{safe_name(recording.name)}.{key}.csv"


def prune_cache(current: Path) -> None:
    """Remove the other cache entries of the same recording (older settings or content)."""
    stem = current.name.rsplit(".", 2)[0]
    for other in current.parent.glob(f"{stem}.*.csv"):
        if other != current and other.name.rsplit(".", 2)[0] == stem:
            other.unlink(missing_ok=True)


@dataclass
class SampleAnalyses:
    """A sample's recording analyses: each recording's cached frame table, by recording name,
    why the recordings that could not be analysed were skipped (in plan order), and the first
    error writing a cache file (the sample then fails with it)."""

    cache_files: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    write_error: str | None = None


def sample_key(bead: SamplePlan, analyses: SampleAnalyses, options: AnalyzeOptions) -> str:
    """Key of a sample's results: its kind, its recordings' keys, what was skipped, settings,
    version, the code of the finish (:data:`FIT_CODE_MODULES`)."""
    parts = {
        "kind": bead.kind,
        "bead_dir": str(bead.bead_dir),
        "recordings": [
            [r.name, analyses.cache_files[r.name].name, analyses.skipped.get(r.name)]
            for r in bead.recordings
        ],
        "problems": list(bead.problems),
        "unmatched": list(bead.unmatched),
        "sources": [str(p) for p in bead.experiment.sources],
        "options": [options.method, options.overlays, options.use_fem, list(options.figures)],
        # a rebuilt model table invalidates the fits
        "model_table": solver.load_table().provenance,
        "version": __version__,
        "code": code_fingerprint(FIT_CODE_MODULES),
        "schema": CACHE_SCHEMA,
    }
    if law := bead_law_options(bead, options):  # only then: the keys of other fits stay
        law_name = law["law"]
        parts["law"] = law
        if law_name in LAW_GRIDS or law_name == "auto":
            tables = sorted(LAW_GRIDS) if law_name == "auto" else [law_name]
            parts["law_tables"] = [solver.load_law_table(t).provenance for t in tables]
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:CACHE_KEY_HEX]


def sample_record_path(bead_out: Path, key: str) -> Path:
    """Where a fitted bead's record (summary row, warnings, files) under ``key`` is kept."""
    return bead_out / CACHE_DIR_NAME / f"bead.{key}.json"


def read_sample_record(bead_out: Path, marker: Path) -> tuple[dict, tuple[dict, ...]] | None:
    """The summary row and issues (as dicts) recorded in ``marker``; None when there is no
    record, it cannot be read, or one of the result files it lists was removed (the bead must
    be redone)."""
    if not marker.is_file():
        return None
    try:
        record = json.loads(marker.read_text(encoding="utf-8"))
        files, row, issues = record["files"], record["row"], record["issues"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not all((bead_out / name).is_file() for name in files):
        return None
    row = {k: math.nan if v is None else v for k, v in row.items()}
    return row, tuple(issues)


def forget_sample_records(bead_out: Path) -> None:
    """Remove every record of a bead's outcome: done before any of its files is written again,
    so that no record vouches for files a run rewrote in part (an interrupted run, a bead that
    fails this time) when a later run asks for that record's key again."""
    for old in (bead_out / CACHE_DIR_NAME).glob("bead.*.json"):
        old.unlink(missing_ok=True)


def write_sample_record(bead_out: Path, marker: Path, row: dict, issues: Sequence[dict]) -> None:
    """Record a fitted bead (after all its files are written): replaces older records."""
    forget_sample_records(bead_out)
    files = sorted(
        p.relative_to(bead_out).as_posix()
        for p in bead_out.rglob("*")
        if p.is_file() and CACHE_DIR_NAME not in p.relative_to(bead_out).parts
    )
    atomic_write_json(marker, {"row": row, "issues": list(issues), "files": files})
