"""`sdt-synth`: Render synthetic SDT recordings of a bead with known G0 and Gamma."""

from __future__ import annotations

from collections.abc import Sequence

from sdt_pipeline.cli._common import make_parser, run
from sdt_pipeline.errors import SDTError

PROG = "sdt-synth"


def build_parser():
    """The argument parser of ``sdt-synth``."""
    return make_parser(PROG, "Render synthetic SDT recordings of a bead with known G0 and Gamma.")


def _main(argv: Sequence[str] | None) -> int:
    build_parser().parse_args(argv)
    raise SDTError("this command is not available yet in this version")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-synth``; returns the exit code."""
    return run(_main, argv, PROG)
