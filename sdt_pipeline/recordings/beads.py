"""Which folders of a ``video_dir`` are the samples (bead or drop folders), and what of the top
is left out and why (the folder rules are :mod:`sdt_pipeline.recordings.discover`'s docstring's).

``video_dir`` is one sample when it holds recordings (files or frame folders) and none of its
sub-folders does; a folder of samples when its sub-folders hold recordings and it holds none.
When both hold some:

- the top's recordings carry no rpm (none in their names, their frames' names or the
  ``[videos]`` table of the top's settings): they are stray files (a ``snapshot.png``) and the
  sub-folders are the samples; each stray file is ignored with the reason;
- one of them carries an rpm: ``video_dir`` is the one sample (as when it has no sample
  sub-folder) and its sample sub-folders are ignored with the reason (analyse each by itself,
  or move the top's recordings into a folder of their own); :attr:`BeadSearch.note` says so.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from sdt_pipeline.config import CONFIG_NAME
from sdt_pipeline.errors import RecordingError
from sdt_pipeline.recordings.folders import (
    IGNORED_DIRS,
    Ignored,
    frame_rpms,
    is_frame_folder,
    recording_paths,
)
from sdt_pipeline.recordings.naming import has_rpm, is_hidden
from sdt_pipeline.recordings.readers import frame_files

__all__ = ["NESTED_SEARCH_DEPTH", "BeadSearch", "find_beads", "search_beads"]

#: How many levels below a video_dir are looked at, when it and its sub-folders hold no
#: recording, to say where recordings are (``video_dir/2026-12-01/B1/...``).
NESTED_SEARCH_DEPTH = 3


@dataclass(frozen=True)
class BeadSearch:
    """The samples of a ``video_dir`` (:func:`search_beads`).

    Attributes
    ----------
    beads : tuple[Path, ...]
        ``(video_dir,)`` or its sub-folders that hold recordings (sorted).
    ignored : tuple[tuple[Path, str], ...]
        What of the top is left out, with the reason: stray files beside sample folders, or
        sample folders inside a ``video_dir`` that is itself a sample.
    note : str
        How the samples were chosen when the top and its sub-folders both hold recordings
        at an rpm ("" otherwise).
    """

    beads: tuple[Path, ...]
    ignored: tuple[Ignored, ...] = ()
    note: str = ""


def _sub_beads(video_dir: Path) -> list[Path]:
    """The sub-folders of ``video_dir`` that hold recordings (sorted)."""
    return [
        p
        for p in sorted(video_dir.iterdir())
        if p.is_dir()
        and not is_hidden(p.name)
        and p.name not in IGNORED_DIRS
        and recording_paths(p)
    ]


def _listed(video_dir: Path, shared_file: Path | None) -> set[str]:
    """The ``[videos]`` keys of the top's settings files (read leniently: their errors are
    said when the samples' settings are loaded)."""
    keys: set[str] = set()
    for path in (video_dir / CONFIG_NAME, shared_file):
        try:
            with Path(path).open("rb") as fh:
                videos = tomllib.load(fh).get("videos", {})
        except (OSError, TypeError, tomllib.TOMLDecodeError):
            continue
        keys.update(videos if isinstance(videos, dict) else ())
    return keys


def _carries_rpm(path: Path, listed: set[str]) -> bool:
    """Whether a recording at the top says its rpm: in its name, ``[videos]`` or, a frame
    folder, its frames' names."""
    stem = path.name if path.is_dir() else path.stem
    if path.name in listed or stem in listed or has_rpm(stem):
        return True
    if path.is_dir():
        return bool(frame_rpms([f.name for f in frame_files(path).frames]))
    return False


def _names(folders: list[Path]) -> str:
    shown = ", ".join(p.name for p in folders[:3])
    return shown + (f" and {len(folders) - 3} more" if len(folders) > 3 else "")


def search_beads(video_dir: str | Path, shared_file: str | Path | None = None) -> BeadSearch:
    """The samples of ``video_dir`` and what of its top is left out (module docstring).

    Parameters
    ----------
    video_dir : path
        A sample folder itself, or a folder of sample sub-folders.
    shared_file : path, optional
        A shared settings file read instead of ``video_dir/experiment.toml`` (``--config``):
        its ``[videos]`` entries give rpm to the top's recordings too.

    Raises
    ------
    RecordingError
        ``video_dir`` is not a folder or holds no recording at all (the message says where
        recordings were seen deeper down, or that ``video_dir`` is itself a frame folder).
    """
    video_dir = Path(video_dir)
    if not video_dir.is_dir():
        raise RecordingError(f"{video_dir}: not a folder")
    top = recording_paths(video_dir)
    subs = _sub_beads(video_dir) if top else []
    if not top or not subs:
        beads = [video_dir] if top else _sub_beads(video_dir)
        if not beads:
            raise _nothing_found(video_dir)
        return BeadSearch(tuple(beads))
    listed = _listed(video_dir, Path(shared_file) if shared_file is not None else None)
    if not any(_carries_rpm(p, listed) for p in top):
        why = (
            f"beside the sample folders of {video_dir} ({_names(subs)}) and no rpm in its name "
            f"or in [videos]: not a recording of any sample (to analyse it, move it into its "
            "sample's folder with its rpm in its name)"
        )
        return BeadSearch(tuple(subs), tuple((p, why) for p in top))
    why = (
        f"holds recordings of its own, inside {video_dir}, which is itself a sample (its "
        f"recordings carry an rpm): not analysed; give it to sdt-analyze by itself, or move "
        f"the recordings of {video_dir} into a folder of their own to analyse every sample"
    )
    note = (
        f"{video_dir} holds recordings at an rpm and sample folders ({_names(subs)}): it is "
        "analysed as one sample, its sample folders are not"
    )
    return BeadSearch((video_dir,), tuple((p, why) for p in subs), note)


def find_beads(video_dir: str | Path) -> list[Path]:
    """The sample folders of ``video_dir`` (:attr:`BeadSearch.beads` of :func:`search_beads`).

    Parameters
    ----------
    video_dir : path
        A bead folder itself, or a folder of bead sub-folders.

    Returns
    -------
    list[Path]
        ``[video_dir]`` when it is a sample, else its sub-folders that hold recordings.

    Raises
    ------
    RecordingError
        As :func:`search_beads`.
    """
    return list(search_beads(video_dir).beads)


def _deeper_recordings(video_dir: Path) -> list[Path]:
    """Folders up to :data:`NESTED_SEARCH_DEPTH` levels below ``video_dir`` that hold
    recordings (not searched below the first such folder of a branch)."""
    found: list[Path] = []
    level = [video_dir]
    for _ in range(NESTED_SEARCH_DEPTH):
        below = []
        for folder in level:
            for p in sorted(folder.iterdir()):
                if not p.is_dir() or is_hidden(p.name) or p.name in IGNORED_DIRS:
                    continue
                (found if recording_paths(p) else below).append(p)
        level = below
    return found


def _nothing_found(video_dir: Path) -> RecordingError:
    """The error for a folder without beads, with a hint where recordings are."""
    base = f"{video_dir}: no recordings found (videos, TIFF stacks or folders of frames)"
    if is_frame_folder(video_dir):
        return RecordingError(
            f"{base}: it is itself a folder of frames (one recording); give the bead folder "
            f"that holds it ({video_dir.parent})"
        )
    deeper = [p for p in _deeper_recordings(video_dir) if p.parent != video_dir]
    if not deeper:
        return RecordingError(f"{base} in it or in its sub-folders")
    shown = ", ".join(str(p.relative_to(video_dir)) for p in deeper[:3])
    more = f" and {len(deeper) - 3} more" if len(deeper) > 3 else ""
    return RecordingError(
        f"{base} in it or in its sub-folders (the beads are looked for one level down); "
        f"recordings were seen deeper, in {shown}{more}: give the folder that holds the bead "
        f"folders, e.g. {deeper[0].parent}"
    )
