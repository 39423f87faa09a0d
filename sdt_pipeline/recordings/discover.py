"""Find the beads and recordings in a folder and give each recording its rpm.

A *bead folder* is a folder holding recordings (files of a suffix in
:data:`~sdt_pipeline.recordings.readers.READERS`, and frame folders). A *frame folder* is a
sub-folder holding image files and nothing that makes it a bead folder (no ``experiment.toml``,
no video, no image whose name carries an rpm or is listed in ``[videos]``).
``find_beads(video_dir)`` returns ``video_dir`` itself when it holds recordings, else each
sub-folder that does.

The rpm of a recording is taken from the ``[videos]`` table of ``experiment.toml`` (key: the file
or folder name, with or without extension) or, failing that, from its name (``B1_6000rpm.avi``,
``6000 RPM.tif``, case-insensitive).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from sdt_pipeline.config import CONFIG_NAME, Experiment
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.recordings.readers import IMAGE_SUFFIXES, READERS, VIDEO_SUFFIXES

__all__ = [
    "IGNORED_DIRS",
    "Recording",
    "RecordingScan",
    "find_beads",
    "find_recordings",
    "rpm_from_name",
    "scan_recordings",
]

# Folders the pipeline itself writes into a video_dir; never recordings.
IGNORED_DIRS = frozenset({"sdt_results", "__pycache__"})

_RPM_RE = re.compile(r"(\d+(?:\.\d+)?)\s*[-_]?\s*rpm(?![a-z])", re.IGNORECASE)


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
    """

    path: Path
    rpm: float
    name: str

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
        One error per recording that was left out (each message names the file).
    """

    recordings: tuple[Recording, ...]
    problems: tuple[RecordingError, ...] = field(default=())


def rpm_from_name(name: str) -> float | None:
    """The rpm written in a file or folder name (``B1_6000rpm.avi``, ``6000 RPM``), or ``None``.

    Raises
    ------
    RecordingError
        The name carries two different rpm values.
    """
    values = {float(m.group(1)) for m in _RPM_RE.finditer(name)}
    if len(values) > 1:
        raise RecordingError(f"{name}: the name carries several rpm values {sorted(values)}")
    return values.pop() if values else None


def _visible(path: Path) -> bool:
    return not path.name.startswith(".")


def _is_frame_folder(folder: Path, videos: dict[str, float] | None = None) -> bool:
    if not folder.is_dir() or folder.name in IGNORED_DIRS or not _visible(folder):
        return False
    listed = set(videos or {})
    images = 0
    for p in folder.iterdir():
        if not _visible(p):
            continue
        if p.name == CONFIG_NAME or p.suffix.lower() in VIDEO_SUFFIXES:
            return False
        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
            if p.name in listed or p.stem in listed or _RPM_RE.search(p.stem):
                return False
            images += 1
    return images > 0


def _recording_paths(folder: Path, videos: dict[str, float] | None = None) -> list[Path]:
    """Recordings directly in ``folder`` (files and frame folders), sorted by name."""
    if _is_frame_folder(folder, videos):
        return []  # a folder of frames is a recording, not a bead
    out = []
    for p in sorted(folder.iterdir()):
        if not _visible(p):
            continue
        is_file = p.is_file() and p.suffix.lower() in READERS
        if is_file or _is_frame_folder(p, videos):
            out.append(p)
    return out


def find_beads(video_dir: str | Path) -> list[Path]:
    """The bead folders of ``video_dir``.

    Parameters
    ----------
    video_dir : path
        A bead folder itself, or a folder of bead sub-folders.

    Returns
    -------
    list[Path]
        ``[video_dir]`` when it holds recordings, else its sub-folders that do (sorted).

    Raises
    ------
    RecordingError
        ``video_dir`` is not a folder or holds no recording at all.
    """
    video_dir = Path(video_dir)
    if not video_dir.is_dir():
        raise RecordingError(f"{video_dir}: not a folder")
    if _recording_paths(video_dir):
        return [video_dir]
    beads = [
        p
        for p in sorted(video_dir.iterdir())
        if p.is_dir() and _visible(p) and p.name not in IGNORED_DIRS and _recording_paths(p)
    ]
    if not beads:
        raise RecordingError(
            f"{video_dir}: no recordings found (videos, TIFF stacks or folders of frames)"
        )
    return beads


def _name_of(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def scan_recordings(bead_dir: str | Path, experiment: Experiment) -> RecordingScan:
    """Find the recordings of a bead and their rpm, collecting the problems instead of stopping.

    Parameters
    ----------
    bead_dir : path
        A bead folder (see :func:`find_beads`).
    experiment : Experiment
        Its settings; ``experiment.videos`` maps file names to rpm.

    Returns
    -------
    RecordingScan
        The good recordings, plus one :class:`RecordingError` per recording without an rpm and
        per ``[videos]`` entry that matches no file.
    """
    bead_dir = Path(bead_dir)
    videos = experiment.videos
    good, problems, used = [], [], set()
    for path in _recording_paths(bead_dir, videos):
        key = path.name if path.name in videos else _name_of(path)
        try:
            if key in videos:
                rpm = videos[key]
                used.add(key)
            else:
                rpm = rpm_from_name(_name_of(path))
        except RecordingError as exc:
            problems.append(RecordingError(f"{path}: {str(exc).split(': ', 1)[-1]}"))
            continue
        if rpm is None:
            problems.append(
                RecordingError(
                    f"{path}: no rpm (not in the [videos] table of {CONFIG_NAME} and none in "
                    "the name, e.g. 'B1_6000rpm.avi')"
                )
            )
            continue
        good.append(Recording(path=path, rpm=float(rpm), name=_name_of(path)))
    for key in sorted(set(videos) - used):
        src = experiment.sources[-1] if experiment.sources else bead_dir / CONFIG_NAME
        problems.append(
            RecordingError(f"{src}: [videos] '{key}' matches no recording in {bead_dir}")
        )
    good.sort(key=lambda r: (r.rpm, r.name))
    return RecordingScan(recordings=tuple(good), problems=tuple(problems))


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
