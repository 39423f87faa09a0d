"""`sdt-model`: forward-model predictions of a spinning elastic bead."""

from __future__ import annotations

from collections.abc import Sequence

from sdt_pipeline.cli._common import make_parser, run
from sdt_pipeline.errors import SDTError

PROG = "sdt-model"


def build_parser():
    """The argument parser of ``sdt-model``."""
    return make_parser(
        PROG, "Forward-model predictions of a spinning elastic bead (FE, biaxial, table)."
    )


def _main(argv: Sequence[str] | None) -> int:
    build_parser().parse_args(argv)
    raise SDTError("this command is not available yet in this version")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-model``; returns the exit code."""
    return run(_main, argv, PROG)
