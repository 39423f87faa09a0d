"""``sdt-analyze DIR --watch``: the terminal side (the live lines, the log) of
:func:`sdt_pipeline.watch.watch_folder`.

On a terminal the lines (one per sample) are rewritten in place; a message (something wrong) is
printed above them. Elsewhere (a pipe, a file) each changed line is printed once.
"""

from __future__ import annotations

import argparse
import logging
from typing import TYPE_CHECKING, TextIO

from sdt_pipeline.cli._capture import LOG_NAME, EarlyRecords, RunLog, library_note

if TYPE_CHECKING:
    from sdt_pipeline import pipeline

__all__ = ["LiveLines", "watch_run"]

PROG = "sdt-analyze"


class LiveLines:
    """The block of live lines at the bottom of a terminal (or lines printed as they change)."""

    def __init__(self, stream: TextIO):
        self.stream = stream
        try:
            self.tty = stream.isatty()
        except (AttributeError, ValueError):
            self.tty = False
        self.lines: list[str] = []

    def _clear(self) -> None:
        if self.tty and self.lines:
            self.stream.write(f"\x1b[{len(self.lines)}F\x1b[J")

    def _draw(self) -> None:
        if self.tty:
            width = 200
            self.stream.write("".join(line[:width] + "\n" for line in self.lines))

    def show(self, lines: list[str]) -> None:
        """Show ``lines`` (one per sample) in place of the previous ones."""
        if self.tty:
            self._clear()
            self.lines = list(lines)
            self._draw()
        else:
            for line in lines:
                if line not in self.lines:
                    self.stream.write(line + "\n")
            self.lines = list(lines)
        self.stream.flush()

    def say(self, text: str) -> None:
        """A message above the block."""
        self._clear()
        self.stream.write(text + "\n")
        self._draw()
        self.stream.flush()


class _LinesHandler(logging.Handler):
    """Log records worth a line on the terminal, printed above the live lines."""

    def __init__(self, lines: LiveLines, level: int):
        super().__init__(level)
        self.lines = lines

    def emit(self, record: logging.LogRecord) -> None:
        from sdt_pipeline.watch import hidden_from_terminal

        if getattr(record, "bead_outcome", False) or hidden_from_terminal(record):
            return
        prefix = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        self.lines.say(f"{PROG}: {prefix}{record.getMessage()}")


def watch_run(
    args: argparse.Namespace,
    options: pipeline.AnalyzeOptions,
    handler: logging.Handler,
    early: EarlyRecords,
):
    """Watch ``args.video_dir`` (``--watch``) with the live lines on the terminal; the batch
    run's result at the end, a plan naming the output folder, and the library note."""
    from sdt_pipeline import pipeline
    from sdt_pipeline.pipeline.plan import check_video_dir
    from sdt_pipeline.watch import WatchOptions, watch_folder

    video_dir = check_video_dir(args.video_dir)
    out = args.out if args.out is not None else video_dir / pipeline.DEFAULT_OUT_NAME
    out.mkdir(parents=True, exist_ok=True)
    logger = logging.getLogger("sdt_pipeline")
    with pipeline.lock_output(out), RunLog(out / LOG_NAME, early=early) as log:
        lines = LiveLines(log.terminal)
        mine = _LinesHandler(lines, handler.level)
        logger.removeHandler(handler)
        logger.addHandler(mine)
        try:
            result = watch_folder(
                video_dir,
                out_dir=out,
                options=options,
                watch=WatchOptions(until_idle_s=args.until_idle),
                show=None if args.quiet else lines.show,  # --quiet: what is wrong only
            )
        finally:
            logger.removeHandler(mine)
            logger.addHandler(handler)
    note = library_note(log.raw_lines(), result.library_warnings, log.path)
    return result, pipeline.RunPlan(video_dir, out, (), options), note
