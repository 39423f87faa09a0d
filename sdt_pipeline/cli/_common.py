"""What every command shares: version flag, one-line error reporting and exit codes."""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import sys
import threading
from collections.abc import Callable, Sequence
from typing import NoReturn

from sdt_pipeline.errors import SDTError
from solver.errors import FEMUnavailableError

EXIT_OK = 0
EXIT_SOME_FAILED = 1
EXIT_USAGE = 2
# Standard output closed by its reader (``| head``): as Python's documentation advises.
EXIT_BROKEN_PIPE = 1


class _VersionAction(argparse.Action):
    """``--version``: the program and the package's version on standard output, then exit 0,
    as argparse's ``version`` action; the version is looked up only then (importlib.metadata:
    ~0.06 s of every start, a program's worker processes included, for a flag rarely given)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kw):
        kw.setdefault("help", "show program's version number and exit")
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0, **kw)

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        import sdt_pipeline

        print(f"{parser.prog} {sdt_pipeline.__version__}")
        parser.exit()


def make_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` with the shared ``--version`` flag."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action=_VersionAction)
    return parser


def law_param(text: str) -> tuple[str, float]:
    """``KEY=NUMBER`` of ``--law-param`` (sdt-fit, sdt-analyze, sdt-model, sdt-synth)."""
    key, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected KEY=NUMBER, got {text!r}") from None


def run(
    command: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None, prog: str
) -> int:
    """Run ``command(argv)``; report an :class:`SDTError` (or a FEM/import problem, or a file
    that cannot be read or written) as one line on stderr and return exit code 2 instead of a
    traceback. A reader that closes standard output
    early (``sdt-model ... | head``) ends the command quietly."""
    try:
        code = command(argv)
        if sys.stdout is not None:  # None: started with standard output closed (``>&-``)
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except (SDTError, FEMUnavailableError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        if exc.filename is None:
            raise  # not about a file the command was given: a bug to see whole
        print(f"{prog}: error: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def exit_process(code: int) -> NoReturn:
    """End a command's process with exit code ``code``, its output flushed, without tearing the
    interpreter down.

    Everything a run writes is closed by then (files in ``with`` blocks, the log by its
    :class:`~sdt_pipeline.cli._capture.RunLog`); the log records are flushed here. What the
    interpreter would still do is free the ~1,300 modules a run imports (numpy, pandas, scipy,
    matplotlib): about 0.2 s of every run, for nothing (mypy's ``hard_exit`` does the same).
    A process exits the usual way when that teardown still has work to do: it loaded MPI
    (DOLFINx, through mpi4py: MPI is finalised there), or a thread of its own or a child
    process is still running (the interpreter waits for them).

    Parameters
    ----------
    code : int
        The exit code (a command's ``main()``).
    """
    if "mpi4py" in sys.modules or _still_running():
        sys.exit(code)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        # a closed pipe (``| head``), a closed or missing stream: nobody left to read it
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stream.flush()
    os._exit(code)


def _still_running() -> bool:
    """A thread other than daemons and this one, or a child process, is still running."""
    me = threading.current_thread()
    if any(t is not me and t.is_alive() and not t.daemon for t in threading.enumerate()):
        return True
    started = sys.modules.get("multiprocessing")  # not imported: no child started by it
    return started is not None and bool(started.active_children())


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so that flushing it at exit raises nothing (the
    recipe of Python's documentation on SIGPIPE)."""
    with contextlib.suppress(OSError, ValueError, io.UnsupportedOperation):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
