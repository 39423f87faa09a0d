"""What a folder holds: a folder of frames (one recording), or recordings and what is not one
(the rules are :mod:`sdt_pipeline.recordings.discover`'s docstring's).
"""

from __future__ import annotations

from pathlib import Path

from sdt_pipeline.config import CONFIG_NAME
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.formats import READERS, VIDEO_SUFFIXES
from sdt_pipeline.recordings.naming import has_rpm, is_apple_double, is_hidden, rpm_from_name
from sdt_pipeline.recordings.readers import frame_files

__all__ = [
    "IGNORED_DIRS",
    "Ignored",
    "classify_folder",
    "frame_rpms",
    "is_frame_folder",
    "recording_paths",
]

#: Folders the pipeline itself writes into a video_dir; never recordings.
IGNORED_DIRS = frozenset({"sdt_results", "__pycache__"})

#: A path left out and why.
Ignored = tuple[Path, str]


def frame_rpms(names: list[str]) -> set[float] | None:
    """The rpm values carried by frame names; None when a name carries several."""
    values: set[float] = set()
    for name in names:
        try:
            value = rpm_from_name(Path(name).stem)
        except RecordingError:
            return None
        if value is not None:
            values.add(value)
    return values


def is_frame_folder(
    folder: Path, videos: dict[str, float] | None = None, *, look_inside: bool = True
) -> bool:
    """Whether ``folder`` is a folder of frames (one recording), per the rules of
    :mod:`sdt_pipeline.recordings.discover`."""
    if not folder.is_dir() or folder.name in IGNORED_DIRS or is_hidden(folder.name):
        return False
    if (folder / CONFIG_NAME).is_file():
        return False
    frames = frame_files(folder).frames
    if not frames:
        return False
    listed = set(videos or {})
    names = [f.name for f in frames]
    rpms = frame_rpms(names)
    if rpms is None or len(rpms) > 1 or (len(frames) == 1 and rpms):
        return False  # images at several rpm, or one image with an rpm: recordings
    if any(f.name in listed or f.stem in listed for f in frames):
        return False
    in_frames = set(names)
    other_rpm = 0
    for p in folder.iterdir():
        if p.name in in_frames or is_hidden(p.name):
            continue
        if p.is_dir():
            if look_inside and is_frame_folder(p, videos, look_inside=False):
                return False  # it holds a frame folder: a bead folder
            continue
        if p.suffix.lower() not in READERS:
            continue
        carries = has_rpm(p.stem) or p.name in listed or p.stem in listed
        if carries and p.suffix.lower() in VIDEO_SUFFIXES:
            return False  # a video at some rpm: a bead folder
        other_rpm += carries
    return other_rpm < 2


def classify_folder(
    folder: Path, videos: dict[str, float] | None
) -> tuple[list[Path], list[Ignored]]:
    """Recordings directly in ``folder`` (files and frame folders, sorted) and what is not."""
    if is_frame_folder(folder, videos):
        return [], []  # a folder of frames is a recording, not a bead
    paths: list[Path] = []
    ignored: list[Ignored] = []
    for p in sorted(folder.iterdir()):
        if is_apple_double(p.name):
            ignored.append((p, "macOS metadata file (AppleDouble '._' copy), not a recording"))
        elif is_hidden(p.name):
            ignored.append((p, "hidden file"))
        elif p.is_file() and p.suffix.lower() in READERS:
            paths.append(p)
        elif p.is_dir():
            if p.name in IGNORED_DIRS:
                continue
            if is_frame_folder(p, videos):
                paths.append(p)
            else:
                ignored.append((p, "a folder that is not a folder of frames"))
        elif p.name != CONFIG_NAME:
            ignored.append(
                (
                    p,
                    f"not a recording (suffix '{p.suffix}')"
                    if p.suffix
                    else "not a recording (no suffix)",
                )
            )
    return paths, ignored


def recording_paths(folder: Path, videos: dict[str, float] | None = None) -> list[Path]:
    """Recordings directly in ``folder`` (files and frame folders), sorted by name."""
    return classify_folder(folder, videos)[0]
