"""`sdt-analyze`: analyse a folder of SDT recordings, one per rotation speed.

Exit status: 0 when no bead failed; 1 when a bead failed or the summary could not be written
(with ``--strict``, also when a bead is not plain ``fitted`` or a recording was skipped); 2 for
usage errors and when another run holds the output folder.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TextIO

from sdt_pipeline.cli._capture import LOG_NAME, EarlyRecords, RunLog, library_note
from sdt_pipeline.cli._common import EXIT_OK, EXIT_SOME_FAILED, exit_process, make_parser, run

if TYPE_CHECKING:
    from sdt_pipeline import pipeline
    from sdt_pipeline.pipeline import BeadOutcome, RunResult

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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sdt-analyze``."""
    from sdt_pipeline import pipeline  # lazy: see the note at the top
    from sdt_pipeline.cli.fit import add_law_options
    from sdt_pipeline.fit import DEFAULT_METHOD, METHODS
    from sdt_pipeline.pipeline.frame_tasks import default_jobs

    jobs = default_jobs()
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
        help="analyse recordings in N parallel processes, long ones in spans of frames "
        f"(default: half the cores this process may use, {jobs}: each process decodes in a "
        "thread while it measures)",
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
        "--list",
        action="store_true",
        help="list what would be analysed (beads, recordings, rpm and its source, frames, "
        "what is ignored and why) and stop",
    )
    return parser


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
    return EXIT_OK


def _options(args: argparse.Namespace, logger: logging.Logger) -> pipeline.AnalyzeOptions:
    import solver  # lazy: see the note at the top
    from sdt_pipeline import pipeline

    use_fem = not args.no_fem
    if use_fem and not solver.fem_available():
        logger.warning("DOLFINx is not available: using the model table only (as --no-fem)")
        use_fem = False
    return pipeline.AnalyzeOptions(
        method=args.method,
        overlays=args.overlays,
        use_fem=use_fem,
        force=args.force,
        jobs=args.jobs,
        config=args.config,
        law=args.law,
        law_params=dict(args.law_param),
    )


def _analyse(
    args: argparse.Namespace, logger: logging.Logger, handler: _TqdmHandler, early: EarlyRecords
) -> tuple[RunResult, pipeline.RunPlan, str]:
    """Plan, take the output folder, run with standard error in the log; the library note."""
    from tqdm import tqdm  # lazy: see the note at the top

    from sdt_pipeline import pipeline

    plan = pipeline.plan_run(args.video_dir, out_dir=args.out, options=_options(args, logger))
    with pipeline.lock_output(plan.out_dir), RunLog(plan.out_dir / LOG_NAME, early=early) as log:
        handler.stream = log.terminal
        try:
            n_recordings = sum(len(b.recordings) for b in plan.beads)
            logger.info("%d bead(s), %d recording(s)", len(plan.beads), n_recordings)
            logger.info("results in %s (log: %s)", plan.out_dir, LOG_NAME)
            with tqdm(
                total=plan.n_steps, file=log.terminal, disable=args.quiet, unit="step", leave=False
            ) as bar:

                def progress(what: str) -> None:
                    bar.set_postfix_str(what, refresh=False)
                    bar.update()

                result = pipeline.run_plan(plan, progress=progress)
        finally:
            handler.stream = sys.stderr
    note = library_note(log.raw_lines(), result.library_warnings, log.path)
    return result, plan, note


def bead_line(bead: BeadOutcome, out_dir: Path) -> str:
    """The terminal line of one bead: its status, its numbers, every warning that changes what
    they are worth (in a few words each), how many recordings were skipped."""
    if bead.status in ("failed", "skipped"):
        return f"{bead.name}: {bead.status}: {bead.message}"
    row = bead.row
    gamma = f"Gamma = {row['Gamma_mN_m']:.4g} ± {row['Gamma_err_mN_m']:.2g} mN/m"
    if row.get("kind") == "drop":  # a liquid drop: no G0
        parts = [f"{bead.name}: {bead.status}: {gamma} (liquid drop)"]
    else:
        G0 = f"G0 = {row['G0_Pa']:.4g} ± {row['G0_err_Pa']:.2g} Pa"
        parts = [f"{bead.name}: {bead.status}: {G0}, {gamma}"]
    if worth := bead.worth_changing:
        words = "; ".join(i.terminal for i in worth)
        parts.append(f"{len(worth)} warning{'s' if len(worth) > 1 else ''}: {words}")
    if advice := [i.terminal for i in bead.issues if i.kind == "advice"]:
        parts.append(f"advice: {advice[0]}")
    if n := bead.recordings_skipped:
        parts.append(f"{n} recording(s) skipped")
    parts.append(f"report: {out_dir / bead.name / 'report.html'}")
    return "; ".join(parts)


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        return _list(args)
    logger, root = logging.getLogger("sdt_pipeline"), logging.getLogger()
    handler = _TqdmHandler(sys.stderr, logging.WARNING if args.quiet else logging.INFO)
    early = EarlyRecords()
    previous_level = logger.level
    logger.addHandler(handler)
    root.addHandler(early)
    logger.setLevel(logging.DEBUG)  # everything to the log file; the terminal filters
    logging.captureWarnings(True)
    try:
        result, plan, note = _analyse(args, logger, handler, early)
    finally:
        logging.captureWarnings(False)
        root.removeHandler(early)
        logger.removeHandler(handler)
        logger.setLevel(previous_level)

    for bead in result.beads:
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
        f"{n} bead(s) {status}"
        for status in ("fitted_with_warnings", "skipped")
        if (n := sum(b.status == status for b in result.beads))
    ]
    if n := result.recordings_skipped:
        parts.append(f"{n} recording(s) skipped")
    return ", ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-analyze``; returns the exit code."""
    return run(_main, argv, PROG)


def console() -> NoReturn:
    """The ``sdt-analyze`` program: :func:`main` on the command line, then the process ends
    (:func:`~sdt_pipeline.cli._common.exit_process`)."""
    exit_process(main())
