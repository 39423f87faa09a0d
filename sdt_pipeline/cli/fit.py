"""`sdt-fit`: Fit G0 and Gamma to a table of rotation speed and aspect ratio."""

from __future__ import annotations

from collections.abc import Sequence

from sdt_pipeline.cli._common import make_parser, run
from sdt_pipeline.errors import SDTError

PROG = "sdt-fit"


def build_parser():
    """The argument parser of ``sdt-fit``."""
    return make_parser(PROG, "Fit G0 and Gamma to a table of rotation speed and aspect ratio.")


def _main(argv: Sequence[str] | None) -> int:
    build_parser().parse_args(argv)
    raise SDTError("this command is not available yet in this version")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-fit``; returns the exit code."""
    return run(_main, argv, PROG)
