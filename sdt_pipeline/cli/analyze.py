"""`sdt-analyze`: analyse a folder of SDT recordings, one per rotation speed."""

from __future__ import annotations

from collections.abc import Sequence

from sdt_pipeline.cli._common import make_parser, run
from sdt_pipeline.errors import SDTError

PROG = "sdt-analyze"


def build_parser():
    """The argument parser of ``sdt-analyze``."""
    return make_parser(
        PROG, "Analyse a folder of SDT recordings (one per rotation speed): G0, Gamma, report."
    )


def _main(argv: Sequence[str] | None) -> int:
    build_parser().parse_args(argv)
    raise SDTError("this command is not available yet in this version")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-analyze``; returns the exit code."""
    return run(_main, argv, PROG)
