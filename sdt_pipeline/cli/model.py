"""`sdt-model`: forward-model predictions of a spinning elastic bead.

Sub-commands (all dimensionless, G0 = R0 = 1):

- ``sweep``: FE equilibria at fixed beta for a list of alpha (DOLFINx);
- ``biaxial``: the same from the paper's biaxial (homogeneous spheroid) model;
- ``table``: build a model table shipped in ``solver/data/`` (``--law``: the neo-Hookean table or
  a law's table over its parameter; in parallel under ``mpirun -n N``), or ``--info``: its
  provenance;
- ``ab``: a(beta), b(beta) of ``d = a sqrt(alpha) + b`` over d in [2.5, 6] from the FE table,
  next to the paper's Table I cubics; saved as JSON;
- ``drop``: the liquid drop (rotating Young–Laplace) for given L/D: alpha, the Vonnegut
  correction factor and V/r**3.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from sdt_pipeline.cli._common import (
    EXIT_OK,
    EXIT_SOME_FAILED,
    exit_process,
    law_param,
    make_parser,
    run,
)
from sdt_pipeline.errors import ConfigError
from solver.laws import LAWS
from solver.mesh import MESH_DIVISIONS

PROG = "sdt-model"
MESHES = tuple(MESH_DIVISIONS)
# "mooney-rivlin: c2; gent: Jm": the parameters of the laws that have any
LAW_PARAMS_HELP = "; ".join(
    f"{name}: {', '.join(p.name for p in law.parameters)}"
    for name, law in LAWS.items()
    if law.parameters
)


def _float_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of numbers: {text!r}"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError("empty list")
    return values


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sdt-model``."""
    parser = make_parser(
        PROG, "Forward-model predictions of a spinning elastic bead (FE, biaxial, table)."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def load_args(p: argparse.ArgumentParser, *, fe: bool) -> None:
        p.add_argument("--beta", type=float, required=True, help="elasto-capillary number")
        p.add_argument(
            "--alpha", type=_float_list, required=True, help="Cauchy numbers, e.g. 5,10,20"
        )
        p.add_argument("--format", choices=("json", "text"), default="json")
        p.add_argument("--contours", action="store_true", help="add the boundary contours")
        if fe:
            p.add_argument("--law", choices=tuple(LAWS), default="neo-hookean")
            p.add_argument(
                "--law-param",
                type=law_param,
                action="append",
                default=[],
                metavar="KEY=VALUE",
                help=f"law parameter ({LAW_PARAMS_HELP}); repeatable",
            )
            p.add_argument("--mesh", choices=MESHES, default="default")

    load_args(sub.add_parser("sweep", help="FE sweep over alpha at fixed beta"), fe=True)
    load_args(sub.add_parser("biaxial", help="biaxial model over alpha at fixed beta"), fe=False)

    p = sub.add_parser(
        "table",
        help="build a model table (FE, minutes; run under `mpirun -n N` to share the columns"
        " among N processes) or show its provenance",
    )
    p.add_argument(
        "--law",
        choices=tuple(LAWS),
        default="neo-hookean",
        help="neo-hookean: the table over (alpha, beta); a law with a parameter: its table over"
        " (alpha, beta, parameter) (default %(default)s)",
    )
    p.add_argument("--out", type=Path, default=None, help="output .npz (default: shipped table)")
    p.add_argument("--mesh", choices=MESHES, default="default")
    p.add_argument(
        "--check",
        type=int,
        default=None,
        metavar="N",
        help="law tables: random off-grid FE solves of the accuracy check (default 32)",
    )
    p.add_argument("--info", action="store_true", help="print the table's provenance only")

    p = sub.add_parser("ab", help="a(beta), b(beta) from the FE table vs the paper's cubics")
    p.add_argument("--format", choices=("json", "text"), default="text")
    p.add_argument(
        "--out", type=Path, default=None, help="JSON output (default: solver/data/ab_fe.json)"
    )
    p.add_argument("--no-save", action="store_true", help="print only")
    _add_drop_parser(sub)
    return parser


def _states_payload(states, *, beta, law, law_params, mesh, model, contours) -> dict:
    out = {
        "model": model,
        "beta": beta,
        "alpha": [st.alpha for st in states],
        "aspect_ratio": [st.aspect_ratio for st in states],
        "d_max": [st.d_max for st in states],
        "d_min": [st.d_min for st in states],
        "volume": [st.volume for st in states],
        "energy_surface": [st.energy_surface for st in states],
        "energy_elastic": [st.energy_elastic for st in states],
        "energy_centrifugal": [st.energy_centrifugal for st in states],
        "newton_iterations": [st.newton_iterations for st in states],
        "negative_modes": [st.negative_modes for st in states],
        "law": law,
        "law_params": law_params,
        "mesh": mesh,
    }
    if contours:
        out["contours_rz"] = [st.contour_rz.tolist() for st in states]
    return out


def _print_states(payload: dict, fmt: str) -> None:
    from sdt_pipeline.io import dumps_json

    if fmt == "json":
        print(dumps_json(payload))
        return
    print(
        f"# {payload['model']} beta={payload['beta']:g} law={payload['law']} mesh={payload['mesh']}"
    )
    print(f"{'alpha':>12} {'d':>12} {'d_max':>12} {'d_min':>12}")
    for a, d, dx, dn in zip(
        payload["alpha"], payload["aspect_ratio"], payload["d_max"], payload["d_min"], strict=True
    ):
        print(f"{a:12.6g} {d:12.8f} {dx:12.8f} {dn:12.8f}")


def _cmd_sweep(args) -> int:
    import solver
    from solver.laws import check_law

    try:
        law, params = check_law(args.law, dict(args.law_param))
    except ValueError as exc:
        raise ConfigError(f"--law/--law-param: {exc}") from None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", solver.SpuriousModeWarning)
            states = solver.sweep(args.beta, args.alpha, law=law, mesh=args.mesh, law_params=params)
        for w in caught:
            print(f"{PROG}: warning: {w.message}", file=sys.stderr)
    except ValueError as exc:
        raise ConfigError(f"--alpha/--beta: {exc}") from None
    except solver.SolverConvergenceError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_SOME_FAILED
    payload = _states_payload(
        states,
        beta=args.beta,
        law=law,
        law_params=params,
        mesh=args.mesh,
        model="fe",
        contours=args.contours,
    )
    _print_states(payload, args.format)
    return EXIT_OK


def _cmd_biaxial(args) -> int:
    import solver

    try:
        states = [solver.biaxial_state(a, args.beta) for a in args.alpha]
    except ValueError as exc:
        raise ConfigError(f"--alpha/--beta: {exc}") from None
    payload = _states_payload(
        states,
        beta=args.beta,
        law="neo-hookean",
        law_params={},
        mesh="biaxial",
        model="biaxial",
        contours=args.contours,
    )
    _print_states(payload, args.format)
    return EXIT_OK


def _cmd_table(args) -> int:
    from sdt_pipeline import __version__
    from sdt_pipeline.io import atomic_write, dumps_json
    from solver.law_table import LAW_GRIDS, law_table_path, load_law_table
    from solver.table import TABLE_PATH, load_table

    tabulated = args.law in LAW_GRIDS
    if args.law != "neo-hookean" and not tabulated:
        raise ConfigError(f"--law: no table for {args.law!r}")
    path = args.out or (law_table_path(args.law) if tabulated else TABLE_PATH)

    def load(p: Path):
        return load_law_table(args.law, p) if tabulated else load_table(p)

    if args.info:
        try:
            table = load(path)
        except FileNotFoundError as exc:
            raise ConfigError(str(exc)) from None
        print(dumps_json(table.provenance))
        return EXIT_OK
    if args.check is not None and (not tabulated or args.check < 0):
        raise ConfigError("--check: a number >= 0, for the tables of a law with a parameter")
    kw = {"writer": atomic_write, "version": __version__, "mesh": args.mesh}
    if tabulated:
        from solver.build_law import N_CHECK, build_law_table

        n_check = N_CHECK if args.check is None else args.check
        out = build_law_table(path, law=args.law, n_check=n_check, **kw)
    else:
        from solver.build import build_table

        out = build_table(path, **kw)
    from mpi4py import MPI  # loaded by the build (after DOLFINx, as the wheel needs)

    if MPI.COMM_WORLD.rank == 0:  # one report, not one per rank
        print(dumps_json({"path": str(out), "provenance": load(out).provenance}))
    return EXIT_OK


def _cmd_ab(args) -> int:
    import numpy as np

    from sdt_pipeline.io import atomic_write_json, dumps_json
    from solver.ab import ab_coefficients
    from solver.table import TABLE_PATH, load_table

    try:
        fe = ab_coefficients("fe")
    except FileNotFoundError as exc:
        raise ConfigError(str(exc)) from None
    paper = ab_coefficients("paper")
    prov = load_table().provenance
    beta = fe.beta_nodes
    pb = beta[beta <= paper.beta_max]
    payload = {
        "d_range": [2.5, 6.0],
        "beta": beta.tolist(),
        "a_fe": fe.a_nodes.tolist(),
        "b_fe": fe.b_nodes.tolist(),
        "a_paper": np.asarray(paper.a(pb)).tolist(),
        "b_paper": np.asarray(paper.b(pb)).tolist(),
        "paper_K_a": paper.to_dict()["K_a"],
        "paper_K_b": paper.to_dict()["K_b"],
        "table": {k: prov.get(k) for k in ("mesh", "law", "date_utc", "git_revision")},
    }
    if not args.no_save:
        out = args.out or (TABLE_PATH.parent / "ab_fe.json")
        atomic_write_json(out, payload)
        payload["saved_to"] = str(out)
    if args.format == "json":
        print(dumps_json(payload))
        return EXIT_OK
    print(f"{'beta':>6} {'a_fe':>9} {'a_paper':>9} {'b_fe':>9} {'b_paper':>9}")
    for i, b in enumerate(beta):
        ap = payload["a_paper"][i] if i < len(pb) else float("nan")
        bp = payload["b_paper"][i] if i < len(pb) else float("nan")
        print(f"{b:6.2f} {fe.a_nodes[i]:9.5f} {ap:9.5f} {fe.b_nodes[i]:9.5f} {bp:9.5f}")
    if "saved_to" in payload:
        print(f"# saved to {payload['saved_to']}")
    return EXIT_OK


def _add_drop_parser(sub) -> None:
    p = sub.add_parser(
        "drop", help="liquid drop: alpha, Vonnegut factor f and V/r**3 for given L/D (exact)"
    )
    p.add_argument(
        "--aspect-ratio", type=_float_list, required=True, help="true L/D values, e.g. 1.5,2,4"
    )
    p.add_argument("--format", choices=("json", "text"), default="json")


def _cmd_drop(args) -> int:
    from sdt_pipeline.io import dumps_json
    from solver.drop import drop_for_aspect_ratio

    rows = []
    for x in args.aspect_ratio:
        try:
            # the first-integral quadrature: ~1e-13 at any L/D (the ODE agrees to 1e-9)
            shape = drop_for_aspect_ratio(x, n_points=2, method="first-integral")
        except ValueError as exc:
            raise ConfigError(f"--aspect-ratio: {exc}") from None
        rows.append(
            {
                "aspect_ratio": x,
                "alpha": shape.alpha,
                "alpha_gap": shape.alpha_gap,
                "vonnegut_factor": shape.vonnegut_factor,
                "volume_over_r3": shape.volume_over_r3,
            }
        )
    if args.format == "json":
        print(dumps_json(rows))
        return EXIT_OK
    print(f"{'L/D':>10} {'alpha':>18} {'4/27-alpha':>12} {'f':>16} {'V/r^3':>16}")
    for r in rows:
        print(
            f"{r['aspect_ratio']:10.6g} {r['alpha']:18.15f} {r['alpha_gap']:12.6e} "
            f"{r['vonnegut_factor']:16.12f} {r['volume_over_r3']:16.12f}"
        )
    return EXIT_OK


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    commands = {
        "sweep": _cmd_sweep,
        "biaxial": _cmd_biaxial,
        "table": _cmd_table,
        "ab": _cmd_ab,
        "drop": _cmd_drop,
    }
    return commands[args.command](args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-model``; returns the exit code."""
    return run(_main, argv, PROG)


def console() -> NoReturn:
    """The ``sdt-model`` program: :func:`main` on the command line, then the process ends
    (:func:`~sdt_pipeline.cli._common.exit_process`)."""
    exit_process(main())
