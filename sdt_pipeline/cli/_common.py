"""What every command shares: version flag, one-line error reporting and exit codes."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from sdt_pipeline import __version__
from sdt_pipeline.errors import SDTError
from solver.errors import FEMUnavailableError

EXIT_OK = 0
EXIT_SOME_FAILED = 1
EXIT_USAGE = 2


def make_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` with the shared ``--version`` flag."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return parser


def run(
    command: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None, prog: str
) -> int:
    """Run ``command(argv)``; report an :class:`SDTError` (or a FEM/import problem) as one line on
    stderr and return exit code 2 instead of a traceback."""
    try:
        return command(argv)
    except (SDTError, FEMUnavailableError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
