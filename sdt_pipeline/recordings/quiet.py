"""Keep what native decoding libraries print (libpng, ffmpeg) off the terminal.

OpenCV's PNG decoder lets libpng print ``libpng error: ...`` to the process's standard error,
and ffmpeg prints ``[ffv1 @ 0x...] ...`` lines for damaged video packets; neither goes through
Python, so neither can be caught as a warning. :class:`NativeStderr` points file descriptor 2 at
a temporary file while a decoding call runs, and hands what was written to the logger at DEBUG
level (the run's log file, not the terminal) and to the message of the frame it concerns;
:func:`quiet_ffmpeg` asks OpenCV to keep ffmpeg silent in the first place.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from pathlib import Path
from types import TracebackType

__all__ = ["NativeStderr", "native_said", "point_fd2_at", "quiet_ffmpeg", "restore_fd2"]

log = logging.getLogger("sdt_pipeline.recordings.readers")

# ffmpeg's AV_LOG_QUIET; read by OpenCV when it first loads its ffmpeg backend.
_FFMPEG_QUIET_LEVEL = "-8"


def quiet_ffmpeg() -> None:
    """Ask OpenCV to set ffmpeg's log level to quiet (unless the user chose a level).

    OpenCV reads ``OPENCV_FFMPEG_LOGLEVEL`` once, when its ffmpeg backend is first used; later
    calls change nothing (:class:`NativeStderr` still catches what is printed then).
    """
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", _FFMPEG_QUIET_LEVEL)


def native_said(text: str) -> str:
    """What a native library printed (:attr:`NativeStderr.text`), as a short parenthesis for a
    message (or nothing)."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return f" ({lines[0]})" if lines else ""


def point_fd2_at(fd: int) -> int | None:
    """Point file descriptor 2 at ``fd`` (Python's pending ``sys.stderr`` output flushed first);
    return a copy of the old descriptor 2 for :func:`restore_fd2`, None when there is no usable
    descriptor 2 (a daemon: nothing is redirected)."""
    with contextlib.suppress(AttributeError, OSError, ValueError):
        sys.stderr.flush()  # what Python wrote before goes where it was meant to
    try:
        saved = os.dup(2)
    except OSError:
        return None
    try:
        os.dup2(fd, 2)
    except OSError:
        os.close(saved)
        return None
    return saved


def restore_fd2(saved: int | None) -> None:
    """Point file descriptor 2 back at ``saved`` (from :func:`point_fd2_at`) and close it."""
    if saved is None:
        return
    os.dup2(saved, 2)
    os.close(saved)


class NativeStderr:
    """Capture what native code writes to file descriptor 2 inside ``with`` blocks.

    Reusable: each ``with`` block appends what was written during it to :attr:`text` (and logs
    it, naming ``source``); :meth:`close` frees the temporary file. Not for concurrent use by
    several threads (file descriptor 2 is the process's).

    Parameters
    ----------
    source : path or str
        What is being decoded (named in the log lines).
    """

    def __init__(self, source: Path | str):
        self.source = source
        self.text = ""
        self._file = None
        self._saved: int | None = None
        self._read_to = 0

    def __enter__(self) -> NativeStderr:
        try:
            if self._file is None:
                self._file = tempfile.TemporaryFile(buffering=0)
        except OSError:  # no temporary file: nothing to capture
            self._saved = None
            return self
        self._saved = point_fd2_at(self._file.fileno())
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._saved is None:
            return
        restore_fd2(self._saved)
        self._saved = None
        fd = self._file.fileno()
        size = os.fstat(fd).st_size
        if size > self._read_to:
            new = os.pread(fd, size - self._read_to, self._read_to).decode(errors="replace")
            self._read_to = size
            self.text += new
            log.debug("%s: the decoder said: %s", self.source, new.strip())

    def close(self) -> None:
        """Free the temporary file (the text is kept)."""
        if self._file is not None:
            self._file.close()
            self._file = None
