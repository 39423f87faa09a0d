"""`sdt-analyze`: analyse a folder of SDT recordings, one per rotation speed.

Exit status: 0 when no bead failed; 1 when a bead failed or the summary could not be written
(with ``--strict``, also when a bead is not plain ``fitted`` or a recording was skipped); 2 for
usage errors and when another run holds the output folder.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import logging
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TextIO

from sdt_pipeline.cli._capture import LOG_NAME, EarlyRecords, RunLog, library_note
from sdt_pipeline.cli._common import (
    EXIT_OK,
    EXIT_SOME_FAILED,
    EXIT_USAGE,
    exit_process,
    make_parser,
    run,
)

if TYPE_CHECKING:
    from sdt_pipeline import pipeline
    from sdt_pipeline.pipeline import RunResult, SampleOutcome

# The pipeline, the fit and the progress bar are imported where the command uses them, not
# here: the frame stage's worker processes import this module (it is the program's main
# module) and need none of them; they start in a fraction of a second instead of seconds.

PROG = "sdt-analyze"


def _positive_int(text: str) -> int:
    """An argparse type: a positive integer (so that the library's errors need not name flags)."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def build_parser(*, jobs: int | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``sdt-analyze``; ``jobs``: the default of ``--jobs`` (None:
    :func:`~sdt_pipeline.measure.workers.default_jobs` now)."""
    from sdt_pipeline import pipeline  # lazy: see the note at the top
    from sdt_pipeline.cli.fit import add_law_options
    from sdt_pipeline.figures import DEFAULT_FIGURE_FORMATS, FIGURE_FORMATS
    from sdt_pipeline.fit import DEFAULT_METHOD, METHODS
    from sdt_pipeline.measure.workers import default_jobs

    jobs = default_jobs() if jobs is None else jobs
    parser = make_parser(
        PROG, "Analyse a folder of SDT recordings (one per rotation speed): G0, Gamma, report."
    )
    parser.epilog = (
        "Each bead ends fitted, fitted_with_warnings, failed or skipped (README). The run's log "
        f"is OUT/{LOG_NAME}; OUT/{pipeline.LOCK_NAME} keeps a second run out. Exit status: 0 "
        "when no bead failed; 1 when one failed (with --strict: also when a bead is not plain "
        "fitted or a recording was skipped); 2 for usage errors and an output folder in use."
    )
    parser.add_argument(
        "video_dir",
        metavar="VIDEO_DIR",
        type=Path,
        help="a bead folder, or a folder of bead folders, with one recording per rotation speed",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"output folder (default: VIDEO_DIR/{pipeline.DEFAULT_OUT_NAME})",
    )
    parser.add_argument(
        "--jobs",
        type=_positive_int,
        default=jobs,
        metavar="N",
        help="analyse recordings in N parallel processes (this one and N-1 workers), long "
        "ones in spans of frames (default: three quarters of the cores this process may use, or "
        f"1 when other work keeps them busy; now {jobs}: each process decodes in a thread while "
        "it measures)",
    )
    parser.add_argument(
        "--method",
        choices=tuple(METHODS),
        default=DEFAULT_METHOD,
        help=f"fit method (default: {DEFAULT_METHOD})",
    )
    add_law_options(parser)  # --law, --law-param (as sdt-fit; [model] law in experiment.toml)
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="shared experiment.toml to use instead of VIDEO_DIR/experiment.toml "
        "(each bead's own experiment.toml still overrides it)",
    )
    parser.add_argument(
        "--overlays",
        choices=pipeline.OVERLAY_MODES,
        default="all",
        help="overlay images: every recording, the most deformed one per bead, or none "
        "(default: all)",
    )
    parser.add_argument(
        "--figures",
        default=",".join(DEFAULT_FIGURE_FORMATS),
        metavar="FORMATS",
        help="write each report's figures also as SAMPLE/figures/NAME.FORMAT, in the formats "
        f"among {', '.join(FIGURE_FORMATS)} joined by commas, or none "
        f"(default: {','.join(DEFAULT_FIGURE_FORMATS)})",
    )
    _add_run_options(parser)
    return parser


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    """How the run goes: the solver, the cache, the terminal, the exit code, live mode."""
    parser.add_argument(
        "--no-fem",
        action="store_true",
        help="use the precomputed model table only, not DOLFINx (automatic when it is absent)",
    )
    parser.add_argument(
        "--force", action="store_true", help="ignore cached per-recording results and redo them"
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar and no informational log lines"
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 unless every bead is plain 'fitted' and no recording was skipped",
    )
    parser.add_argument(
        "--watch",
        action="store_true",
        help="follow VIDEO_DIR while a camera fills it: measure each frame as it lands, keep "
        "the results and OUT/live.html current, one live line per sample (none with --quiet); "
        "end on Ctrl-C (or --until-idle) as a batch run",
    )
    parser.add_argument(
        "--until-idle",
        type=float,
        default=None,
        metavar="S",
        help="with --watch: stop after S seconds without a new file",
    )
    parser.add_argument(
        "--list",
        action="store_true",
        help="list what would be analysed (beads, recordings, rpm and its source, frames, "
        "what is ignored and why) and stop",
    )


class _TqdmHandler(logging.Handler):
    """Log lines on the terminal that do not break the progress bar; a bead's outcome is left
    to its own line at the end."""

    def __init__(self, stream: TextIO, level: int):
        super().__init__(level)
        self.stream = stream

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm  # lazy: see the note at the top

        if getattr(record, "bead_outcome", False):
            return
        prefix = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        tqdm.write(f"{PROG}: {prefix}{record.getMessage()}", file=self.stream)


def _list(args: argparse.Namespace) -> int:
    """``--list``: what a run would analyse, nothing analysed."""
    from sdt_pipeline import pipeline  # lazy: see the note at the top
    from sdt_pipeline.pipeline.plan import check_video_dir
    from sdt_pipeline.recordings import describe_run

    check_video_dir(args.video_dir)
    out = args.out if args.out is not None else args.video_dir / pipeline.DEFAULT_OUT_NAME
    listing = describe_run(args.video_dir, shared_file=args.config, out_dir=out)
    for line in listing.lines():
        print(line)
    # a bead that cannot be analysed makes the run a usage error: the listing says so too
    return EXIT_USAGE if any(bead.error for bead in listing.beads) else EXIT_OK


def options_from_args(args: argparse.Namespace) -> pipeline.AnalyzeOptions:
    """The run's options from the command line, by the one function that also checks
    :func:`sdt_pipeline.analyze`'s keywords."""
    from sdt_pipeline.pipeline.session import options_from_keywords  # lazy: see the top

    return options_from_keywords(
        method=args.method,
        overlays=args.overlays,
        figures=args.figures,
        use_fem=not args.no_fem,
        force=args.force,
        jobs=args.jobs,
        config=args.config,
        law=args.law,
        law_params=dict(args.law_param),
    )


class _Session:
    """The command line's context of a run: the log file (standard error in it) and the
    progress bar; the library note once it is over."""

    def __init__(self, args: argparse.Namespace, handler: _TqdmHandler, early: EarlyRecords):
        self.args, self.handler, self.early = args, handler, early
        self.log: RunLog | None = None

    @contextlib.contextmanager
    def __call__(self, plan: pipeline.RunPlan) -> Iterator[Callable[[str], None]]:
        from tqdm import tqdm  # lazy: see the note at the top

        logger = logging.getLogger("sdt_pipeline")
        with RunLog(plan.out_dir / LOG_NAME, early=self.early) as log:
            self.log = log
            self.handler.stream = log.terminal
            try:
                n_recordings = sum(len(b.recordings) for b in plan.samples)
                logger.info("%d sample(s), %d recording(s)", len(plan.samples), n_recordings)
                logger.info("results in %s (log: %s)", plan.out_dir, LOG_NAME)
                with tqdm(
                    total=plan.n_steps,
                    file=log.terminal,
                    disable=self.args.quiet,
                    unit="step",
                    leave=False,
                ) as bar:

                    def progress(what: str) -> None:
                        bar.set_postfix_str(what, refresh=False)
                        bar.update()

                    yield progress
            finally:
                self.handler.stream = sys.stderr


def _analyse(
    args: argparse.Namespace, handler: _TqdmHandler, early: EarlyRecords
) -> tuple[RunResult, pipeline.RunPlan, str]:
    """The run (:func:`~sdt_pipeline.pipeline.session.analyze_folder`, as the Python API's),
    with standard error in the log; the library note."""
    from sdt_pipeline.pipeline.session import analyze_folder  # lazy: see the note at the top

    if args.watch:
        from sdt_pipeline.cli.watch import watch_run

        return watch_run(args, options_from_args(args), handler, early)

    session = _Session(args, handler, early)
    plan, result = analyze_folder(
        args.video_dir, out_dir=args.out, options=options_from_args(args), session=session
    )
    note = library_note(session.log.raw_lines(), result.library_warnings, session.log.path)
    return result, plan, note


def bead_line(bead: SampleOutcome, out_dir: Path) -> str:
    """The terminal line of one bead: its status, its numbers, every warning that changes what
    they are worth (in a few words each), how many recordings were skipped."""
    if bead.status in ("failed", "skipped"):
        return f"{bead.name}: {bead.status}: {bead.message}"
    from sdt_pipeline.kinds import kind_of

    text = kind_of(bead.row.get("kind") or "").terminal_text(bead.row)
    parts = [f"{bead.name}: {bead.status}: {text}"]
    if worth := bead.worth_changing:
        words = "; ".join(i.terminal for i in worth)
        parts.append(f"{len(worth)} warning{'s' if len(worth) > 1 else ''}: {words}")
    if advice := [i.terminal for i in bead.issues if i.kind == "advice"]:
        parts.append(f"advice: {advice[0]}")
    if n := bead.recordings_skipped:
        parts.append(f"{n} recording(s) skipped")
    parts.extend(bead.unmatched_entries)
    parts.append(f"report: {out_dir / bead.name / 'report.html'}")
    return "; ".join(parts)


def _start_workers_early(argv: Sequence[str] | None, default: int, *, fork: bool = False) -> None:
    """Start the frame stage's workers now, while the parser, the pipeline and the plan are
    imported and made (:func:`~sdt_pipeline.measure.workers.start_early`; ``fork``: forked
    from this process, see there), when ``argv`` asks for a batch run (``default``: the run's
    default ``--jobs``): the parser judges the arguments afterwards (wrong ones cost a
    start)."""
    from sdt_pipeline.measure.workers import start_early

    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help", "--list", "--watch", "--version") for a in argv):
        return
    early = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    early.add_argument("--jobs", type=int, default=None)
    try:
        jobs = early.parse_known_args(argv)[0].jobs
    except (argparse.ArgumentError, SystemExit):
        return
    start_early(default if jobs is None else jobs, fork=fork)


def _main(argv: Sequence[str] | None, *, program: bool = False) -> int:
    """The command; ``program``: this process is the ``sdt-analyze`` program, at its first
    step (its workers are forked from it: it has no thread, file or lock yet to hand down)."""
    from sdt_pipeline.measure.workers import default_jobs, discard_early

    # decided once: the workers started early would count as other work in a second look
    jobs = default_jobs()
    _start_workers_early(argv, jobs, fork=program)
    try:
        return _run_main(argv, jobs)
    finally:
        discard_early()


def _run_main(argv: Sequence[str] | None, jobs: int) -> int:
    parser = build_parser(jobs=jobs)
    args = parser.parse_args(argv)
    if args.until_idle is not None and (not args.watch or not args.until_idle >= 0):
        parser.error("--until-idle S needs --watch and S >= 0 seconds")
    if args.law_param and args.law is None:
        parser.error("--law-param needs --law (the law the parameters belong to)")
    if args.list:
        return _list(args)
    logger, root = logging.getLogger("sdt_pipeline"), logging.getLogger()
    quiet = args.quiet or args.watch  # a watch shows its live lines, and what is wrong
    handler = _TqdmHandler(sys.stderr, logging.WARNING if quiet else logging.INFO)
    early = EarlyRecords()
    previous_level = logger.level
    logger.addHandler(handler)
    root.addHandler(early)
    logger.setLevel(logging.DEBUG)  # everything to the log file; the terminal filters
    logging.captureWarnings(True)
    try:
        result, plan, note = _analyse(args, handler, early)
    finally:
        logging.captureWarnings(False)
        root.removeHandler(early)
        logger.removeHandler(handler)
        logger.setLevel(previous_level)

    for bead in result.samples:
        failed = bead.status == "failed"
        print(bead_line(bead, plan.out_dir), file=sys.stderr if failed else sys.stdout)
    if note:
        print(f"{PROG}: note: {note}", file=sys.stderr)
    if result.summary_error is not None:
        print(f"{PROG}: error: {result.summary_error}", file=sys.stderr)
    else:
        print(f"summary: {result.summary_path}")
    if result.any_failed:
        return EXIT_SOME_FAILED
    if args.strict and not result.strictly_fitted:
        print(f"{PROG}: --strict: {_not_strictly_fitted(result)}", file=sys.stderr)
        return EXIT_SOME_FAILED
    return EXIT_OK


def _not_strictly_fitted(result: RunResult) -> str:
    """Why a run that failed nothing is not plain fitted, in words."""
    parts = [
        f"{n} sample(s) {status}"
        for status in ("fitted_with_warnings", "skipped")
        if (n := sum(b.status == status for b in result.samples))
    ]
    if n := result.recordings_skipped:
        parts.append(f"{n} recording(s) skipped")
    return ", ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-analyze``; returns the exit code."""
    return run(_main, argv, PROG)


def console() -> NoReturn:
    """The ``sdt-analyze`` program: :func:`main` on the command line (the frame stage's workers
    forked from this process), then the process ends
    (:func:`~sdt_pipeline.cli._common.exit_process`)."""
    exit_process(run(functools.partial(_main, program=True), None, PROG))
