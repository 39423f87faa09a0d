"""`sdt-fit`: Fit G0 and Gamma to a table of rotation speed and aspect ratio."""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.cli._common import EXIT_OK, exit_process, law_param, make_parser, run
from sdt_pipeline.config.ranges import check_plausible
from sdt_pipeline.errors import ConfigError, InputTableError
from sdt_pipeline.fit import (
    COEFFICIENT_SOURCES,
    DEFAULT_METHOD,
    LAW_CHOICES,
    METHODS,
    PAPER_MIN_ASPECT_RATIO,
    RPM_RELATIVE_ACCURACY,
    fit_measurements,
)
from sdt_pipeline.fit.inputs import format_cell, validate_table
from sdt_pipeline.io import atomic_write_text, dumps_json
from solver.laws import LAWS

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

PROG = "sdt-fit"


def add_law_options(p: argparse.ArgumentParser) -> None:
    """``--law`` and ``--law-param`` (shared by sdt-fit and sdt-analyze)."""
    params = "; ".join(
        f"{name}: {', '.join(q.name for q in law.parameters)}"
        for name, law in LAWS.items()
        if law.parameters
    )
    p.add_argument(
        "--law",
        choices=LAW_CHOICES,
        default=None,
        help="strain-energy law of the bead: neo-hookean (default), mooney-rivlin, gent (their"
        " parameter fitted with G0 and Gamma unless --law-param fixes it), or auto (fit every"
        " law, choose by AIC, say when the data cannot tell them apart)",
    )
    p.add_argument(
        "--law-param",
        type=law_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"fix a law parameter ({params}); repeatable",
    )


def law_options(args: argparse.Namespace) -> dict[str, Any]:
    """The fit keywords of ``--law``/``--law-param`` (none when neither was given)."""
    if args.law is None and not args.law_param:
        return {}
    return {"law": args.law, "law_params": dict(args.law_param)}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sdt-fit``."""
    p = make_parser(PROG, "Fit G0 and Gamma to a table of rotation speed and aspect ratio.")
    p.add_argument(
        "table",
        type=Path,
        metavar="TABLE.csv",
        help="CSV with 'rpm' (or 'omega_rad_s') and 'aspect_ratio', optionally"
        " 'aspect_ratio_err' (true, refraction-corrected d = d_max/d_min)",
    )
    p.add_argument("--R0-um", type=float, required=True, help="bead radius at rest (µm)")
    p.add_argument("--R0-err-um", type=float, default=0.0, help="1-sigma error of R0 (µm)")
    p.add_argument("--rho-bead", type=float, required=True, help="bead density (kg/m³)")
    p.add_argument("--rho-fluid", type=float, required=True, help="outer fluid density (kg/m³)")
    p.add_argument(
        "--rho-err", type=float, default=0.0, help="1-sigma error of each density (kg/m³)"
    )
    p.add_argument(
        "--rpm-rel-err",
        type=float,
        default=RPM_RELATIVE_ACCURACY,
        help="relative accuracy of the rotation rate, a common scale error (default %(default)g)",
    )
    p.add_argument(
        "--d-rel-sys",
        type=float,
        default=0.0,
        help="relative accuracy of the measured aspect ratios beyond their error bars (a"
        " systematic of the shape measurement; sdt-analyze uses 5e-4, or 0.2 pixel over the"
        " narrowest speed's width where that is more; default %(default)g)",
    )
    p.add_argument(
        "--method",
        choices=tuple(METHODS),
        default=DEFAULT_METHOD,
        help="; ".join(f"{m.name}: {m.summary}" for m in METHODS.values()),
    )
    p.add_argument(
        "--coefficients",
        choices=COEFFICIENT_SOURCES,
        default="fe",
        help="a(beta), b(beta) of the paper method: this project's FE fit or the paper's"
        " Table I cubics (default %(default)s)",
    )
    p.add_argument(
        "--min-d",
        type=float,
        default=PAPER_MIN_ASPECT_RATIO,
        help="paper method: smallest d of the points on the line (default %(default)g)",
    )
    fe = p.add_mutually_exclusive_group()
    fe.add_argument(
        "--fe-check",
        dest="fe_check",
        action="store_true",
        default=None,
        help="forward method: always run the direct DOLFINx check at the optimum"
        " (default: when DOLFINx is available)",
    )
    fe.add_argument(
        "--no-fe-check", dest="fe_check", action="store_false", help="skip the FE check"
    )
    add_law_options(p)
    p.add_argument(
        "--mesh",
        default=None,
        help="mesh of the FE check: coarse|default|fine or a number of divisions"
        " (default: the model table's mesh)",
    )
    p.add_argument("--format", choices=("json", "text"), default="text")
    p.add_argument("--out", type=Path, help="write the result here instead of standard output")
    return p


def read_table(path: Path) -> pd.DataFrame:
    """Read ``path`` as CSV into a DataFrame; :class:`InputTableError` names the file."""
    if not path.is_file():
        raise InputTableError(f"{path}: no such file")
    try:
        return pd.read_csv(path, comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputTableError(f"{path}: not a readable CSV table ({first})") from None


#: The columns sdt-fit reads.
READ_COLUMNS = ("rpm", "omega_rad_s", "aspect_ratio", "aspect_ratio_err")


def _written_columns() -> set[str]:
    """The columns of sdt-analyze's per-rpm tables (``measurements.csv``): known, not read."""
    # lazy: the measurement package loads OpenCV, which sdt-fit needs for nothing else
    from sdt_pipeline.drop.aggregate import DROP_RPM_COLUMNS

    return {*DROP_RPM_COLUMNS, "used_in_fit"}


def table_notes(table: pd.DataFrame) -> list[str]:
    """What the fit of ``table`` would pass over in silence: a column it does not read
    (neither one of :data:`READ_COLUMNS` nor one sdt-analyze writes), named with the closest
    column it reads; and rows that repeat a point (the same values in the columns read),
    which the fit counts as independent points."""
    notes = []
    unknown = [str(c) for c in table.columns if str(c) not in READ_COLUMNS]
    if unknown:
        written = _written_columns()
        for col in (c for c in unknown if c not in written):
            close = difflib.get_close_matches(col, READ_COLUMNS, n=1, cutoff=0.6)
            hint = f"did you mean '{close[0]}'?" if close else f"it reads {', '.join(READ_COLUMNS)}"
            notes.append(f"column '{col}' is not read ({hint})")
    read = [c for c in READ_COLUMNS if c in table.columns]
    if read:
        rows = table[read].reset_index(drop=True)
        for _, group in rows[rows.duplicated(keep=False)].groupby(read, dropna=False):
            numbers = " and ".join(str(i + 1) for i in group.index)
            values = ", ".join(f"{c} {format_cell(group.iloc[0][c])}" for c in read)
            notes.append(
                f"rows {numbers} are the same point ({values}): the fit counts each as an "
                "independent measurement; remove the copies if they are one"
            )
    return notes


#: The options checked against the plausible values of their settings key.
_PLAUSIBLE = (("--rho-bead", "rho_bead_kg_m3"), ("--rho-fluid", "rho_fluid_kg_m3"),
              ("--R0-um", "R0_um"), ("--rpm-rel-err", "rpm_rel_err"))  # fmt: skip


def check_options(args: argparse.Namespace) -> None:
    """A value of ``--rho-bead``, ``--rho-fluid``, ``--R0-um``, ``--rpm-rel-err`` outside its
    plausible range (:mod:`sdt_pipeline.config.ranges`) is a :class:`ConfigError` saying the
    likely unit slip."""
    for option, key in _PLAUSIBLE:
        value = getattr(args, option.lstrip("-").replace("-", "_"))
        if (problem := check_plausible(key, value, name=option)) is not None:
            raise ConfigError(problem)
    if args.method == "contour":  # its input is the frames' outlines, not a table of d
        raise ConfigError(
            f"--method contour: {args.table} is a table of d; the contour fit needs the frames'"
            " edge points: run sdt-analyze on the recordings (it uses the contour method by"
            " itself for a bead with one or two speeds)"
        )


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    check_options(args)
    table = read_table(args.table)
    validate_table(table, source=str(args.table))  # its errors before the notes
    for note in table_notes(table):
        print(f"{PROG}: warning: {args.table}: {note}", file=sys.stderr)
    result = fit_measurements(
        table,
        R0_um=args.R0_um,
        R0_err_um=args.R0_err_um,
        rho_bead_kg_m3=args.rho_bead,
        rho_fluid_kg_m3=args.rho_fluid,
        rho_err_kg_m3=args.rho_err,
        rpm_rel_err=args.rpm_rel_err,
        aspect_ratio_rel_sys=args.d_rel_sys,
        method=args.method,
        coefficients=args.coefficients,
        paper_min_aspect_ratio=args.min_d,
        fe_check=args.fe_check,  # the methods without an FE check ignore it
        fe_mesh=int(args.mesh) if args.mesh and args.mesh.isdigit() else args.mesh,
        source=str(args.table),
        **law_options(args),
    )
    text = dumps_json(result.to_dict()) if args.format == "json" else result.report()
    if args.out is not None:
        atomic_write_text(args.out, text + "\n")
    else:
        sys.stdout.write(text + "\n")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-fit``; returns the exit code."""
    return run(_main, argv, PROG)


def console() -> NoReturn:
    """The ``sdt-fit`` program: :func:`main` on the command line, then the process ends
    (:func:`~sdt_pipeline.cli._common.exit_process`)."""
    exit_process(main())
