"""Find the beads and recordings in a folder and give each recording its rpm.

A *bead folder* is a folder holding recordings: files of a suffix in
:data:`~sdt_pipeline.recordings.formats.READERS`, and frame folders
(:mod:`~sdt_pipeline.recordings.folders` tells them apart). A *frame folder* is a
sub-folder whose images follow one numbering pattern (``frame_0001.png`` ...; see
:func:`~sdt_pipeline.recordings.readers.frame_files`) and which is not itself a bead folder: it
holds no ``experiment.toml``, no frame folder, no video carrying an rpm (in its name or in
``[videos]``), at most one other image or stack carrying an rpm, and its frames' names do not
carry different rpm values (``B1_6000rpm.png``, ``B1_9000rpm.png`` are two one-image
recordings). Stray files in a frame folder (a ``preview.avi``, a ``snapshot_9000rpm.png``) are
ignored and listed, as are hidden and macOS AppleDouble (``._*``) files everywhere.
``find_beads(video_dir)`` returns ``video_dir`` itself when it holds recordings, else each
sub-folder that does; when none does, the error says where deeper recordings were seen; when
both do, :mod:`~sdt_pipeline.recordings.beads` decides (stray files without an rpm at the top
of a folder of beads are ignored, listed with the reason).

The rpm of a recording is taken from the ``[videos]`` table of ``experiment.toml`` (key: the file
or folder name, with or without extension) or, failing that, from its name (``B1_6000rpm.avi``,
``6000 RPM.tif``, case-insensitive) or, for a frame folder, from its frames' names. When both
``[videos]`` and the name give an rpm and they differ by more than :data:`RPM_REFINEMENT_REL`,
the recording is left out with a problem naming both (an ambiguity the user must resolve: a
typo in either is as likely); within it, the ``[videos]`` value is taken as a calibrated rate.
Two recordings at one rpm are kept (a repeated measurement); :func:`duplicate_rpms` lists them,
and :func:`sdt_pipeline.checks.check_bead` fails the bead when their shapes disagree.

``[recordings] exclude`` leaves recordings out without moving files (listed as ignored); an
entry matching no recording is a problem.
"""

from __future__ import annotations

import fnmatch
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.config import CONFIG_NAME, Experiment
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.recordings.beads import NESTED_SEARCH_DEPTH, find_beads
from sdt_pipeline.recordings.folders import classify_folder, frame_rpms
from sdt_pipeline.recordings.naming import rpm_from_name
from sdt_pipeline.recordings.readers import frame_files
from sdt_pipeline.recordings.run import RunSlice, run_of, run_slices

__all__ = [
    "NESTED_SEARCH_DEPTH",
    "RPM_REFINEMENT_REL",
    "Recording",
    "RecordingScan",
    "duplicate_rpms",
    "find_beads",
    "find_recordings",
    "rpm_from_name",
    "rpm_source",
    "scan_recordings",
]

#: A [videos] rpm within this fraction of the rpm in the file's name is a calibrated value of
#: the same speed (rotation rates are accurate to about 1 %); further apart, one of them is wrong.
RPM_REFINEMENT_REL = 0.01


@dataclass(frozen=True)
class Recording:
    """One recording of a bead at one rotation speed.

    Attributes
    ----------
    path : Path
        Video file, TIFF/image file or frame folder.
    rpm : float
        Rotation speed in revolutions per minute.
    name : str
        Short name (file name without extension, or folder name).
    rpm_source : str
        Where the rpm came from (``[videos] "B1_a.avi" in .../experiment.toml``, ``its name``);
        informative, not compared.
    run : RunSlice or None
        A segment of a run (one recording with speed steps, :mod:`~.run`): the slice of the
        file's frames at this speed; None: the whole file is at ``rpm``.
    """

    path: Path
    rpm: float
    name: str
    rpm_source: str = field(default="", compare=False)
    run: RunSlice | None = None

    @property
    def omega_rad_s(self) -> float:
        """Angular velocity ``2 π rpm / 60`` in rad/s."""
        return float(omega_from_rpm(self.rpm))


@dataclass(frozen=True)
class RecordingScan:
    """The recordings of a bead folder that can be analysed, and the problems met on the way.

    Attributes
    ----------
    recordings : tuple[Recording, ...]
        Recordings with an rpm, sorted by rpm then name.
    problems : tuple[RecordingError, ...]
        One error per recording that was left out for a reason the user must resolve (no rpm,
        an rpm in the name contradicting ``[videos]``), and per ``[videos]`` or
        ``[recordings] exclude`` entry that matches no recording (each message names the file).
    ignored : tuple[tuple[Path, str], ...]
        Everything else that was not taken as a recording or a frame, with the reason: hidden
        and AppleDouble files, files that are not recordings, stray files in frame folders,
        recordings excluded by ``[recordings] exclude``.
    unmatched : tuple[UnmatchedEntry, ...]
        The settings entries matching no recording (also in ``problems``: not a recording
        left out).
    """

    recordings: tuple[Recording, ...]
    problems: tuple[RecordingError, ...] = field(default=())
    ignored: tuple[tuple[Path, str], ...] = field(default=())
    unmatched: tuple[UnmatchedEntry, ...] = field(default=())

    @property
    def left_out(self) -> tuple[RecordingError, ...]:
        """The problems that are recordings left out (the others: :attr:`unmatched`)."""
        entries = {u.message for u in self.unmatched}
        return tuple(p for p in self.problems if str(p) not in entries)


@dataclass(frozen=True)
class UnmatchedEntry:
    """A ``[videos]`` or ``[recordings] exclude`` entry of ``source`` that matches no recording
    of ``bead_dir``; ``entry`` names it (``[videos] 'B1_6000rpm'``)."""

    source: Path
    entry: str
    bead_dir: Path

    @property
    def short(self) -> str:
        """A few words: the entry and what is wrong with it."""
        return f"{self.entry} matches no recording"

    @property
    def message(self) -> str:
        """The whole message, naming the file and the folder."""
        return f"{self.source}: {self.short} in {self.bead_dir}"


def _name_of(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def videos_source(key: str, experiment: Experiment) -> Path | None:
    """The settings file whose ``[videos]`` table holds ``key`` (the last one read), or None."""
    for path in reversed(experiment.sources):
        try:
            with path.open("rb") as fh:
                if key in tomllib.load(fh).get("videos", {}):
                    return path
        except (OSError, tomllib.TOMLDecodeError):
            continue
    return None


def rpm_source(name: str, experiment: Experiment) -> str:
    """Where a recording's rpm comes from, in words, from its name (as in ``recording``).

    ``[videos] "<key>" in <file>`` when a ``[videos]`` entry names it (file or folder name,
    with or without extension), else ``its name``.
    """
    for key in experiment.videos:
        if key == name or Path(key).stem == name:
            src = videos_source(key, experiment)
            return f'[videos] "{key}"' + (f" in {src}" if src else "")
    return "its name"


def _excluded_by(path: Path, patterns: tuple[str, ...]) -> str | None:
    """The ``[recordings] exclude`` entry that matches ``path`` (name or stem), if any."""
    for pattern in patterns:
        if fnmatch.fnmatchcase(path.name, pattern) or fnmatch.fnmatchcase(_name_of(path), pattern):
            return pattern
    return None


def _rpm_of(path: Path, experiment: Experiment, used: set[str]) -> tuple[float, str]:
    """``(rpm, where it came from)`` of one recording; ``used`` collects the [videos] keys used.

    Raises
    ------
    RecordingError
        No rpm, several in the name, or the name and ``[videos]`` disagree (naming both).
    """
    videos = experiment.videos
    key = path.name if path.name in videos else _name_of(path)
    try:
        named = rpm_from_name(_name_of(path))
    except RecordingError as exc:
        if key not in videos:
            raise RecordingError(f"{path}: {str(exc).split(': ', 1)[-1]}") from None
        named = None  # [videos] decides
    if key in videos:
        used.add(key)
        rpm = float(videos[key])
        src = videos_source(key, experiment)
        source = f'[videos] "{key}"' + (f" in {src}" if src else "")
        if named is not None and abs(rpm - named) > RPM_REFINEMENT_REL * max(rpm, named):
            raise RecordingError(
                f"{path}: its name says {named:g} rpm but {source} says {rpm:g} rpm; correct "
                "the one that is wrong (rename the file, or change or remove the [videos] "
                "entry): left out until they agree"
            )
        return rpm, source
    if named is not None:
        return named, "its name"
    if path.is_dir():
        common = frame_rpms([f.name for f in frame_files(path).frames])
        if common is not None and len(common) == 1:
            return common.pop(), "its frames' names"
    raise RecordingError(
        f"{path}: no rpm (not in the [videos] table of {CONFIG_NAME} and none in the name, "
        "e.g. 'B1_6000rpm.avi')"
    )


def scan_recordings(bead_dir: str | Path, experiment: Experiment) -> RecordingScan:
    """Find the recordings of a bead and their rpm, collecting the problems instead of stopping.

    Parameters
    ----------
    bead_dir : path
        A bead folder (see :func:`find_beads`).
    experiment : Experiment
        Its settings: ``experiment.videos`` maps file names to rpm, ``experiment.exclude``
        leaves recordings out.

    Returns
    -------
    RecordingScan
        The good recordings; one :class:`RecordingError` per recording without an rpm, per
        recording whose name and ``[videos]`` entry disagree, and per ``[videos]`` or
        ``[recordings] exclude`` entry that matches no recording; everything ignored with the
        reason.
    """
    bead_dir = Path(bead_dir)
    paths, ignored = classify_folder(bead_dir, experiment.videos)
    good, problems, used, excluding = [], [], set(), set()
    for path in paths:
        pattern = _excluded_by(path, experiment.exclude)
        if pattern is not None:
            excluding.add(pattern)
            used.update({path.name, _name_of(path)})  # its [videos] entry is not stray
            ignored.append((path, f"excluded by [recordings] exclude '{pattern}'"))
            continue
        if path.is_dir():
            ignored.extend(frame_files(path).ignored)
        run = run_of(path, experiment)
        if run is not None:
            used.add(run.key)
            good += _run_recordings(path, run, experiment, problems)
            continue
        try:
            rpm, source = _rpm_of(path, experiment, used)
        except RecordingError as exc:
            problems.append(exc)
            continue
        good.append(Recording(path=path, rpm=rpm, name=_name_of(path), rpm_source=source))
    src = experiment.sources[-1] if experiment.sources else bead_dir / CONFIG_NAME
    unmatched = [
        UnmatchedEntry(videos_source(key, experiment) or src, f"[videos] '{key}'", bead_dir)
        for key in sorted({*experiment.videos, *experiment.runs} - used)
    ]
    unmatched += [
        UnmatchedEntry(src, f"[recordings] exclude '{pattern}'", bead_dir)
        for pattern in experiment.exclude
        if pattern not in excluding
    ]
    good.sort(key=lambda r: (r.rpm, r.name))
    logs = {r.run.log.source: r.path.name for r in good if r.run is not None}
    ignored = [(p, f"the instrument's log of {logs[str(p)]}") if str(p) in logs else (p, why)
               for p, why in ignored]  # fmt: skip
    ignored.sort(key=lambda item: str(item[0]))
    return RecordingScan(
        recordings=tuple(good),
        problems=(*problems, *(RecordingError(u.message) for u in unmatched)),
        ignored=tuple(ignored),
        unmatched=tuple(unmatched),
    )


def _run_recordings(path: Path, run, experiment: Experiment, problems: list) -> list[Recording]:
    """One recording per segment of a run (:mod:`~.run`); its problems go to ``problems``."""
    try:
        slices, trouble = run_slices(path, run, experiment)
    except RecordingError as exc:
        problems.append(exc)
        return []
    problems.extend(trouble)
    stem = _name_of(path)
    out = []
    for piece in slices:
        seg = piece.segment
        source = f"{piece.log.source}, segment {seg.index} ({seg.start_s:g} to {seg.end_s:g} s)"
        name = f"{stem}_seg{seg.index:02d}"
        out.append(Recording(path, seg.rpm, name, rpm_source=source, run=piece))
    return out


def duplicate_rpms(recordings: tuple[Recording, ...] | list[Recording]) -> list[list[Recording]]:
    """The groups of two or more recordings at one rpm (each group sorted by name)."""
    groups: dict[float, list[Recording]] = {}
    for rec in recordings:
        groups.setdefault(float(rec.rpm), []).append(rec)
    return [sorted(g, key=lambda r: r.name) for _, g in sorted(groups.items()) if len(g) > 1]


def find_recordings(
    bead_dir: str | Path, experiment: Experiment, *, strict: bool = False
) -> list[Recording]:
    """The recordings of a bead with their rpm, sorted by rpm.

    Parameters
    ----------
    bead_dir : path
        A bead folder.
    experiment : Experiment
        Its settings (for the ``[videos]`` table).
    strict : bool, keyword-only
        When true, raise the first problem (a recording without rpm, a ``[videos]`` entry with
        no file); when false (default) leave such recordings out. Use :func:`scan_recordings`
        to get the good recordings *and* the list of problems.

    Raises
    ------
    RecordingError
        ``strict`` and a problem was found, or the folder holds no recording with an rpm.
    """
    scan = scan_recordings(bead_dir, experiment)
    if strict and scan.problems:
        raise scan.problems[0]
    if not scan.recordings:
        detail = f" ({scan.problems[0]})" if scan.problems else ""
        raise RecordingError(f"{bead_dir}: no recording with a known rpm{detail}")
    return list(scan.recordings)
