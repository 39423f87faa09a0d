"""`sdt-analyze`: analyse a folder of SDT recordings, one per rotation speed."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from tqdm import tqdm

import solver
from sdt_pipeline import pipeline
from sdt_pipeline.cli._common import EXIT_OK, EXIT_SOME_FAILED, make_parser, run
from sdt_pipeline.fit import DEFAULT_METHOD, METHODS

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
    parser = make_parser(
        PROG, "Analyse a folder of SDT recordings (one per rotation speed): G0, Gamma, report."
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
        default=1,
        metavar="N",
        help="analyse recordings in N parallel processes (default: 1)",
    )
    parser.add_argument(
        "--method",
        choices=tuple(METHODS),
        default=DEFAULT_METHOD,
        help=f"fit method (default: {DEFAULT_METHOD})",
    )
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
    return parser


class _TqdmHandler(logging.Handler):
    """Log lines on stderr that do not break the progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        prefix = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        tqdm.write(f"{PROG}: {prefix}{record.getMessage()}", file=sys.stderr)


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    logger = logging.getLogger("sdt_pipeline")
    handler = _TqdmHandler()
    logger.addHandler(handler)
    previous_level = logger.level
    logger.setLevel(logging.WARNING if args.quiet else logging.INFO)
    try:
        use_fem = not args.no_fem
        if use_fem and not solver.fem_available():
            logger.warning("DOLFINx is not available: using the model table only (as --no-fem)")
            use_fem = False
        options = pipeline.AnalyzeOptions(
            method=args.method,
            overlays=args.overlays,
            use_fem=use_fem,
            force=args.force,
            jobs=args.jobs,
            config=args.config,
        )
        plan = pipeline.plan_run(args.video_dir, out_dir=args.out, options=options)
        n_recordings = sum(len(b.recordings) for b in plan.beads)
        logger.info("%d bead(s), %d recording(s)", len(plan.beads), n_recordings)
        logger.info("results in %s", plan.out_dir)
        with tqdm(
            total=plan.n_steps, file=sys.stderr, disable=args.quiet, unit="step", leave=False
        ) as bar:

            def progress(what: str) -> None:
                bar.set_postfix_str(what, refresh=False)
                bar.update()

            result = pipeline.run_plan(plan, progress=progress)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(previous_level)

    for bead in result.beads:
        if bead.status == "fitted":
            row = bead.row
            print(
                f"{bead.name}: G0 = {row['G0_Pa']:.4g} ± {row['G0_err_Pa']:.2g} Pa, "
                f"Gamma = {row['Gamma_mN_m']:.4g} ± {row['Gamma_err_mN_m']:.2g} mN/m; "
                f"report: {plan.out_dir / bead.name / 'report.html'}"
            )
        else:
            print(f"{PROG}: {bead.name} failed: {bead.message}", file=sys.stderr)
    print(f"summary: {result.summary_path}")
    return EXIT_OK if result.all_fitted else EXIT_SOME_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-analyze``; returns the exit code."""
    return run(_main, argv, PROG)
