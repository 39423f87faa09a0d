"""Keep library output off the terminal: a run's log file under the output folder.

While a run holds :class:`RunLog`, the process's file descriptor 2 (C-level standard error,
inherited by the worker processes) and Python's ``sys.stderr`` point at ``<out>/sdt-analyze.log``,
Python warnings go to the ``logging`` system, and every log record of the run (debug level
and up) is written to the same file. What libraries print there (``libpng error: ...``,
``[ffv1 @ 0x...] ...``, numpy's RuntimeWarnings) is told apart from the log's own records after
the run (:meth:`RunLog.raw_lines`) and summarised in words by :func:`library_note`. The
progress bar and the run's own messages go to :attr:`RunLog.terminal`, the standard error the
command started with.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import TextIO

from sdt_pipeline.recordings.quiet import point_fd2_at, restore_fd2

__all__ = ["LOG_NAME", "EarlyRecords", "RunLog", "library_note"]

LOG_NAME = "sdt-analyze.log"
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
# The start of a line written by the log's formatter (anything else was printed by a library).
_RECORD = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} [A-Z]+ ")
# What printed a raw line, and what it means, first match wins.
_SOURCES = (
    (re.compile(r"libpng"), "libpng", "damaged PNG frames"),
    (re.compile(r"^\[[\w.-]+ @ 0x[0-9a-fA-F]+\]"), "ffmpeg", "damaged or truncated video data"),
    (re.compile(r"\[ ?WARN:|OpenCV"), "OpenCV", "files OpenCV could not read"),
    (re.compile(r"\w+Warning: "), "Python", "numerical edge cases in a worker process"),
)


class EarlyRecords(logging.Handler):
    """Keeps the records logged before the log file is open, to write them into it then."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def _terminal_stream() -> tuple[TextIO, bool]:
    """The stream the terminal's messages go to while fd 2 is redirected, and whether it is a
    new one (a copy of fd 2) to close afterwards."""
    try:
        on_fd2 = sys.stderr.fileno() == 2
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        on_fd2 = False  # a test's capture, or no stderr: it is not redirected with fd 2
    if not on_fd2:
        return sys.stderr, False
    # closed by RunLog.__exit__
    stream = open(os.dup(2), "w", buffering=1, encoding="utf-8", errors="backslashreplace")  # noqa: SIM115
    return stream, True


class RunLog:
    """The log file of one run, and the redirection of standard error into it.

    Parameters
    ----------
    path : Path
        The log file (replaced: it holds this run only).
    early : EarlyRecords, optional
        Records logged before, written first.

    Attributes
    ----------
    terminal : TextIO
        Where the terminal's messages and the progress bar go meanwhile.
    """

    def __init__(self, path: Path, *, early: EarlyRecords | None = None):
        self.path = Path(path)
        self.terminal: TextIO = sys.stderr
        self._early = early
        self._handler: logging.FileHandler | None = None
        self._saved_fd: int | None = None
        self._saved_stderr: TextIO | None = None
        self._stream: TextIO | None = None
        self._own_terminal = False

    def __enter__(self) -> RunLog:
        self.path.write_bytes(b"")  # this run only; then both writers append (O_APPEND)
        handler = logging.FileHandler(self.path, mode="a", encoding="utf-8")
        handler.setLevel(logging.DEBUG)
        handler.setFormatter(logging.Formatter(LOG_FORMAT))
        if self._early is not None:
            for record in self._early.records:
                handler.handle(record)
            logging.getLogger().removeHandler(self._early)
        logging.getLogger().addHandler(handler)
        self._handler = handler
        self.terminal, self._own_terminal = _terminal_stream()
        try:  # fd 2 in append mode onto the log: its lines interleave with the records
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except OSError:  # the log cannot be opened again: Python's stderr still is redirected
            self._saved_fd = None
        else:  # None: no file descriptor 2 to redirect
            self._saved_fd = point_fd2_at(fd)
            os.close(fd)
        self._saved_stderr = sys.stderr
        self._stream = open(2, "w", buffering=1, closefd=False, errors="backslashreplace")
        sys.stderr = self._stream
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._stream is not None:
            with contextlib.suppress(OSError, ValueError):
                self._stream.close()  # closefd=False: fd 2 stays open
            self._stream = None
        sys.stderr = self._saved_stderr
        restore_fd2(self._saved_fd)
        self._saved_fd = None
        if self._own_terminal:
            self.terminal.close()
        self.terminal = sys.stderr
        if self._handler is not None:
            logging.getLogger().removeHandler(self._handler)
            self._handler.close()

    def raw_lines(self) -> list[str]:
        """The lines of the log that libraries printed (not records of the log)."""
        try:
            text = self.path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return []
        lines, in_record = [], False
        for line in text.splitlines():
            if _RECORD.match(line):
                in_record = True  # a record's own continuation lines follow it indented
                continue
            if in_record and line.startswith((" ", "\t")):
                continue
            in_record = False
            if line.strip():
                lines.append(line)
        return lines


def library_note(raw_lines: Sequence[str], library_warnings: Sequence[str], log: Path) -> str:
    """One sentence saying what the libraries' output kept in ``log`` was about ('' if none)."""
    counts: Counter[tuple[str, str]] = Counter()
    for line in raw_lines:
        source = next(((n, m) for rx, n, m in _SOURCES if rx.search(line)), ("other", "other"))
        counts[source] += 1
    parts = [
        f"{n} line(s) from {name} ({meaning})" if name != "other" else f"{n} other line(s)"
        for (name, meaning), n in counts.items()
    ]
    if library_warnings:
        kinds = sorted({w.split(": ")[1] for w in library_warnings if w.count(": ") >= 2})
        parts.append(
            f"{len(library_warnings)} warning(s) of numpy/scipy/matplotlib "
            f"({', '.join(kinds) or 'warnings'}: numerical edge cases while measuring or "
            "fitting; what they changed is in the beads' own warnings)"
        )
    if not parts:
        return ""
    return f"library output kept in {log}: " + "; ".join(parts)
