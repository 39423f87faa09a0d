"""``sdt-synth --G0-final-Pa X --fps F``: a gel whose modulus changes, one recording at one
speed (:mod:`sdt_pipeline.synth.gel`)."""

from __future__ import annotations

import argparse

from sdt_pipeline.synth import SynthBead, SynthCamera, SynthInputError
from sdt_pipeline.synth.gel import GEL_RAMPS, GelSetting, synthesize_gel

__all__ = ["GEL_EPILOG", "add_gel_arguments", "print_gel_summary", "synthesize_gel_bead"]

#: The gel's lines of ``sdt-synth --help``.
GEL_EPILOG = """
A gel whose modulus changes (--G0-final-Pa): one recording at one --rpm, frames 1/--fps apart,
G0 going from --G0-Pa to --G0-final-Pa (linear, or exponential with --G0-tau-s), Gamma fixed;
truth.json's gel.frames has G0, alpha, beta and d of every frame:
  sdt-synth demo/ --name G1 --G0-Pa 8 --G0-final-Pa 10 --Gamma-mN-m 30 --R0-um 800 \\
      --rpm 12000 --fps 0.2 --frames 64 --binning 2 --format tiff
"""


def add_gel_arguments(gel: argparse._ArgumentGroup) -> None:
    """The options of a gel whose G0 changes (``--G0-final-Pa`` makes one)."""
    gel.add_argument(
        "--G0-final-Pa",
        type=float,
        help="G0 changes from --G0-Pa to this: one recording at one --rpm, --fps",
    )
    gel.add_argument("--G0-ramp", choices=GEL_RAMPS, default="linear",
                     help="linear: to --G0-final-Pa at the last frame; exponential: towards it, "
                     "time constant --G0-tau-s (%(default)s)")  # fmt: skip
    gel.add_argument("--G0-tau-s", type=float, help="the exponential's time constant (s)")
    gel.add_argument("--gel-log", action="store_true",
                     help="the instrument's 1 Hz log beside it: a run of one speed, frame 0 at "
                     "--run-start-s")  # fmt: skip


def synthesize_gel_bead(args: argparse.Namespace, camera: SynthCamera) -> SynthBead:
    """Render the gel the options describe, through ``camera``."""
    needed = (("--G0-Pa", args.G0_Pa), ("--Gamma-mN-m", args.Gamma_mN_m),
              ("--R0-um", args.R0_um), ("--rpm", args.rpm), ("--fps", args.fps))  # fmt: skip
    missing = [flag for flag, value in needed if value is None]
    if missing:
        raise SynthInputError(f"--G0-final-Pa (a gel): missing {', '.join(missing)}")
    if len(args.rpm) != 1 or args.shapes is not None or args.transient:
        raise SynthInputError("--G0-final-Pa: one --rpm, no --shapes, no --transient")
    return synthesize_gel(
        args.out_dir,
        rpm=args.rpm[0],
        gel=GelSetting(args.G0_Pa, args.G0_final_Pa, args.G0_ramp, args.G0_tau_s),
        Gamma_N_m=args.Gamma_mN_m * 1e-3,
        R0_um=args.R0_um,
        fps=args.fps,
        n_frames=args.frames,
        rho_bead_kg_m3=args.rho_bead,
        rho_fluid_kg_m3=args.rho_fluid,
        source="table" if args.source == "auto" else args.source,
        law=args.law,
        law_params=dict(args.law_param),
        camera=camera,
        jitter_px=args.jitter_px,
        name=args.name or "G1",
        fmt=args.format,
        seed=args.seed,
        log_interval_s=1.0 if args.gel_log else None,
        start_s=args.run_start_s,
        overwrite=args.overwrite,
    )


def print_gel_summary(result: SynthBead) -> None:
    """What was written (the CLI prints; the library does not)."""
    gel, frames = result.truth["gel"], result.truth["gel"]["frames"]
    print(
        f"{result.bead_dir}: one recording of a gel at {result.truth['rpm'][0]:g} rpm, "
        f"{len(frames)} frames over {gel['duration_s']:g} s, G0 {frames[0]['G0_Pa']:.4g} -> "
        f"{frames[-1]['G0_Pa']:.4g} Pa ({gel['ramp']}), Gamma = "
        f"{result.truth['Gamma_mN_m']:.4g} mN/m, d {frames[0]['aspect_ratio']:.4f} -> "
        f"{frames[-1]['aspect_ratio']:.4f}"
    )
