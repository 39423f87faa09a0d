"""Which files of a watched folder are complete: never read a file half-way.

A camera (or a copy) writes a frame, then the next: a file is *settled* when its size and
modification time have not changed for :data:`SETTLE_S` seconds of watching, or at once when
its own bytes say it is whole (:func:`ends_whole`: a PNG's last chunk, a JPEG's end marker; so
a frame that appears by rename, written elsewhere then moved in, is read as it lands). A writer
that pauses longer than that in the middle of a file is caught afterwards, as the file then
changes after it was measured (:meth:`~sdt_pipeline.watch.frames.GrowingFolder.sync`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

__all__ = ["SETTLE_S", "FileSig", "Settler", "ends_whole", "file_sig"]

#: Seconds a file's size and modification time must stay the same before it is read.
SETTLE_S = 1.0
#: The last bytes of a whole file, by suffix: a PNG's ``IEND`` chunk (with its CRC), a JPEG's
#: end-of-image marker.
_WHOLE_ENDS = {
    ".png": b"\x00\x00\x00\x00IEND\xaeB`\x82",
    ".jpg": b"\xff\xd9",
    ".jpeg": b"\xff\xd9",
}


def ends_whole(path: Path) -> bool:
    """Whether ``path`` ends as a whole file of its kind ends (a PNG, a JPEG; False for any
    other kind: those settle by waiting)."""
    end = _WHOLE_ENDS.get(path.suffix.lower())
    if end is None:
        return False
    try:
        with open(path, "rb") as handle:
            handle.seek(-len(end), os.SEEK_END)
            return handle.read() == end
    except OSError:  # gone, or shorter than the marker
        return False


class FileSig(NamedTuple):
    """A file as last seen: its name, size and modification time (ns)."""

    name: str
    size: int
    mtime_ns: int


def file_sig(path: Path) -> FileSig | None:
    """``path``'s signature, None when it is gone."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return FileSig(path.name, st.st_size, st.st_mtime_ns)


class Settler:
    """Remembers when each file was last seen to change (``clock`` seconds, monotonic)."""

    def __init__(self, settle_s: float = SETTLE_S, clock=time.monotonic):
        self.settle_s, self.clock = settle_s, clock
        self._seen: dict[Path, tuple[FileSig, float]] = {}

    def settled_prefix(self, paths: Iterable[Path]) -> tuple[list[FileSig], bool]:
        """The signatures of the leading files of ``paths`` that are settled (in order, up to
        the first that is not, or is gone), and whether all of them are."""
        now = self.clock()
        out: list[FileSig] = []
        complete = True
        for path in paths:  # every file is looked at: each settles on its own clock
            sig = file_sig(path)
            seen = self._seen.get(path)
            if sig is None:
                self._seen.pop(path, None)
            elif seen is None or seen[0] != sig:
                self._seen[path] = (sig, now)
            waited = seen is not None and seen[0] == sig and now - seen[1] >= self.settle_s
            if sig is None or not (waited or (ends_whole(path) and file_sig(path) == sig)):
                complete = False
            elif complete:
                out.append(sig)
        return out, complete

    def settled(self, path: Path) -> FileSig | None:
        """One file's signature when it is settled, else None."""
        sigs, complete = self.settled_prefix([path])
        return sigs[0] if complete else None

    def quiet_s(self, paths: Iterable[Path]) -> float:
        """Seconds since the last change seen among ``paths`` (those looked at by
        :meth:`settled_prefix` and not forgotten); 0 when none was seen."""
        seen = [self._seen[p][1] for p in paths if p in self._seen]
        return self.clock() - max(seen) if seen else 0.0

    def forget(self, paths: Iterable[Path]) -> None:
        """Stop remembering ``paths`` (measured files whose signature is kept elsewhere)."""
        for path in paths:
            self._seen.pop(path, None)
