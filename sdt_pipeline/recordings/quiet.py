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
import threading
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


class _SharedCapture:
    """File descriptor 2 pointed at one temporary file while any thread is inside a
    :class:`NativeStderr` block (several threads decode at once; fd 2 is the process's)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.file = None
        self.depth = 0
        self.saved: int | None = None
        self.taken = 0  # how far the blocks that ended have taken the file's text

    def enter(self) -> bool:
        """Start a block; whether anything is captured (there is a temporary file and a usable
        descriptor 2)."""
        with self.lock:
            if self.depth == 0:
                try:
                    if self.file is None:
                        # kept open for the process: every block shares it
                        self.file = tempfile.TemporaryFile(buffering=0)  # noqa: SIM115
                except OSError:  # no temporary file: nothing to capture
                    return False
                self.saved = point_fd2_at(self.file.fileno())
                if self.saved is None:
                    return False
            self.depth += 1
            return True

    def leave(self) -> str:
        """End a block; the whole lines written that no block ending earlier took (each line
        goes to one block, though maybe to another thread's, written meanwhile). A line still
        being written (no newline yet) is left to a later block; the last block to end takes
        the rest."""
        with self.lock:
            fd = self.file.fileno()
            size = os.fstat(fd).st_size
            text = os.pread(fd, size - self.taken, self.taken) if size > self.taken else b""
            self.depth -= 1
            if self.depth > 0:  # others still write: only up to the last newline
                text = text[: text.rfind(b"\n") + 1]
            self.taken += len(text)
            if self.depth == 0:
                restore_fd2(self.saved)
                self.saved = None
                os.ftruncate(fd, 0)  # nobody reads it now: start again from empty
                os.lseek(fd, 0, os.SEEK_SET)  # (fd 2 wrote through the same offset)
                self.taken = 0
            return text.decode(errors="replace")


_CAPTURE = _SharedCapture()


class NativeStderr:
    """Capture what native code writes to file descriptor 2 inside ``with`` blocks.

    Reusable: each ``with`` block appends what was written during it to :attr:`text` (and logs
    it, naming ``source``). Safe with several threads: while any of them is inside a block,
    fd 2 points at one shared temporary file, and each block that ends takes the whole lines
    written to it that no block ending earlier took (so a line another thread's decoder printed
    at the same moment may be named with this source, but never cut: a line without its newline
    yet waits for a later block, and the last block to end takes the rest; native decoders print
    only for damaged data, and ffmpeg is asked to keep quiet).

    Parameters
    ----------
    source : path or str
        What is being decoded (named in the log lines).
    """

    def __init__(self, source: Path | str):
        self.source = source
        self.text = ""
        self._capturing = False

    def __enter__(self) -> NativeStderr:
        self._capturing = _CAPTURE.enter()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if not self._capturing:
            return
        new = _CAPTURE.leave()
        self._capturing = False
        if new:
            self.text += new
            log.debug("%s: the decoder said: %s", self.source, new.strip())
