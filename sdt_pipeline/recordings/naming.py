"""What file names say: the rpm written in them, and the numbering pattern of a frame sequence.

Pure functions of names (no file system access):

- :func:`rpm_from_name`: ``B1_6000rpm.avi`` -> 6000;
- :func:`name_template`: ``frame_0001.png`` -> ``frame_#.png`` (every run of digits replaced by
  ``#``, case folded), the pattern shared by the frames of one sequence;
- :func:`frame_sequence`: the names of a folder split into its frames (the names of its
  dominant template, in natural order) and the others;
- :func:`natural_key`: sort key that puts ``frame_2`` before ``frame_10``;
- :func:`is_hidden`, :func:`is_apple_double`: names that are never data.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

from sdt_pipeline.errors import RecordingError

__all__ = [
    "FrameSequence",
    "frame_sequence",
    "is_apple_double",
    "is_hidden",
    "name_template",
    "natural_key",
    "rpm_from_name",
]

_RPM_RE = re.compile(r"(\d+(?:\.\d+)?)\s*[-_]?\s*rpm(?![a-z])", re.IGNORECASE)
_DIGITS_RE = re.compile(r"\d+")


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


def has_rpm(name: str) -> bool:
    """Whether the name carries an rpm (``6000rpm``), whatever its value(s)."""
    return _RPM_RE.search(name) is not None


def is_apple_double(name: str) -> bool:
    """A macOS metadata file (``._frame_0001.png``) that copies from a Mac leave beside files."""
    return name.startswith("._")


def is_hidden(name: str) -> bool:
    """A hidden file or folder (``.DS_Store``, ``.git``, AppleDouble ``._*`` files)."""
    return name.startswith(".")


def name_template(name: str) -> str:
    """The numbering pattern of a name: digit runs replaced by ``#``, lower case.

    >>> name_template("Frame_0012.PNG")
    'frame_#.png'
    """
    return _DIGITS_RE.sub("#", name.lower())


def natural_key(name: str) -> list[int | str]:
    """Sort key of a name with its digit runs compared as numbers (``f2`` before ``f10``)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


@dataclass(frozen=True)
class FrameSequence:
    """The names of a folder split into one frame sequence and the rest.

    Attributes
    ----------
    frames : tuple[str, ...]
        The names that follow the folder's dominant template, in natural order.
    others : tuple[str, ...]
        The other names given (sorted).
    template : str
        The frames' template (``frame_#.png``); ``""`` when the names follow no common one
        (every name different: then all of them are frames).
    """

    frames: tuple[str, ...]
    others: tuple[str, ...]
    template: str


def frame_sequence(names: Iterable[str]) -> FrameSequence:
    """The frames among the image names of one folder: those of its dominant template.

    The template shared by most names wins (ties: the one whose first name sorts first). When
    every name has its own template (no numbering at all), all names are frames, as a folder of
    differently named images.

    Parameters
    ----------
    names : iterable of str
        Image file names of one folder (hidden ones already left out).

    Returns
    -------
    FrameSequence
    """
    names = sorted(names, key=natural_key)
    if not names:
        return FrameSequence((), (), "")
    counts = Counter(name_template(n) for n in names)
    best = max(counts.values())
    if best == 1 and len(names) > 1:
        return FrameSequence(tuple(names), (), "")
    # ties: the template met first in natural order
    template = next(name_template(n) for n in names if counts[name_template(n)] == best)
    frames = tuple(n for n in names if name_template(n) == template)
    others = tuple(sorted(n for n in names if name_template(n) != template))
    return FrameSequence(frames, others, template)
