"""`sdt-synth`: Render synthetic SDT recordings of a bead with known G0 and Gamma."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from sdt_pipeline.cli._common import EXIT_OK, make_parser, run

PROG = "sdt-synth"

EPILOG = """\
The bead's recordings go to OUT_DIR/NAME/ (one per rpm) with experiment.toml (read by
sdt-analyze) and truth.json (G0, Gamma, alpha, beta, d per rpm, R0, offsets, settings, seed,
shape source). Run it once per bead with the same OUT_DIR to make a multi-bead video_dir.

example:
  sdt-synth demo/ --name B1 --G0-Pa 12 --Gamma-mN-m 30 --R0-um 800 \\
      --rpm 6000 9000 12000 15000 --binning 2 --frames 6 --transient 2 --seed 1
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sdt-synth``."""
    from sdt_pipeline.synth import FORMATS, SHAPE_SOURCES, RenderSettings

    d = RenderSettings()
    p = make_parser(PROG, "Render synthetic SDT recordings of a bead with known G0 and Gamma.")
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = EPILOG
    p.add_argument("out_dir", metavar="OUT_DIR", type=Path, help="video_dir to write into")
    p.add_argument("--name", default="B1", help="bead name: folder and file prefix (B1)")

    bead = p.add_argument_group("bead and fluid")
    bead.add_argument("--G0-Pa", type=float, help="shear modulus (Pa)")
    bead.add_argument("--Gamma-mN-m", type=float, help="interfacial energy (mN/m)")
    bead.add_argument("--R0-um", type=float, help="radius at rest (µm)")
    bead.add_argument("--rho-bead", type=float, default=997.0, help="kg/m3 (997)")
    bead.add_argument("--rho-fluid", type=float, default=1900.0, help="kg/m3 (1900)")
    bead.add_argument("--rpm", type=float, nargs="+", help="rotation speeds")
    bead.add_argument(
        "--shapes",
        type=Path,
        help="explicit shapes instead of the model: .npz with 'rpm' (n,) and "
        "'contours_rz_um' (n, N, 2: r, z in µm, pole to equator)",
    )
    bead.add_argument(
        "--source",
        choices=SHAPE_SOURCES,
        default="auto",
        help="shape model (auto: fe, table, biaxial)",
    )
    bead.add_argument("--mesh", default="default", help="FE mesh for --source fe (default)")
    bead.add_argument(
        "--viscosity-Pa-s",
        type=float,
        help="outer fluid viscosity for the buoyancy offset (default: inviscid limit)",
    )

    rec = p.add_argument_group("recordings")
    rec.add_argument("--frames", type=int, default=6, help="frames per recording (6)")
    rec.add_argument("--transient", type=int, default=2, help="transient frames first (2)")
    rec.add_argument("--format", choices=FORMATS, default="png", help="png folders, tiff, avi")
    rec.add_argument("--seed", type=int, default=0, help="random seed (0)")
    rec.add_argument("--tilt-deg", type=float, default=0.0, help="tilt of the axis (0)")
    rec.add_argument("--jitter-px", type=float, default=0.3, help="centre jitter (0.3 px)")
    rec.add_argument(
        "--transient-offset-um", type=float, default=20.0, help="extra transient offset (20)"
    )
    rec.add_argument("--no-R0", action="store_true", help="leave R0_um out of experiment.toml")
    rec.add_argument("--R0-err-um", type=float, help="R0_err_um written with R0_um")
    rec.add_argument("--allow-clipping", action="store_true", help="let the bead leave the frame")
    rec.add_argument(
        "--overwrite", action="store_true", help="write into an existing, non-empty bead folder"
    )

    cam = p.add_argument_group("optics and camera (before binning)")
    cam.add_argument("--binning", type=int, default=1, help="camera binning (1)")
    cam.add_argument(
        "--pixel-size-um", type=float, default=d.pixel_size_um, help="along the axis (%(default)s)"
    )
    cam.add_argument(
        "--frame-shape",
        type=int,
        nargs=2,
        metavar=("ROWS", "COLS"),
        default=d.frame_shape,
        help="frame size in pixels (%(default)s)",
    )
    cam.add_argument(
        "--refractive-index",
        type=float,
        default=d.refractive_index,
        help="of the outer fluid: magnification across the axis (%(default)s)",
    )
    cam.add_argument(
        "--axis", choices=("horizontal", "vertical"), default=d.axis, help="(%(default)s)"
    )
    cam.add_argument(
        "--capillary-diameter-um",
        type=float,
        default=d.capillary_diameter_um,
        help="inner diameter: where the wall lines are (%(default)s)",
    )
    cam.add_argument(
        "--psf-sigma-um", type=float, default=d.psf_sigma_um, help="Gaussian PSF (%(default)s)"
    )
    cam.add_argument(
        "--bit-depth", type=int, choices=(8, 16), default=d.bit_depth, help="(%(default)s)"
    )
    cam.add_argument(
        "--full-well-e",
        type=float,
        default=d.full_well_e,
        help="electrons at full scale: sets the photon noise (%(default)s)",
    )
    cam.add_argument(
        "--read-noise-e", type=float, default=d.read_noise_e, help="electrons rms (%(default)s)"
    )
    cam.add_argument(
        "--peak-fraction",
        type=float,
        default=d.bead_peak_fraction,
        help="signal of a 2 R0 path, fraction of full scale; > 1 saturates (%(default)s)",
    )
    cam.add_argument(
        "--background-fraction",
        type=float,
        default=d.background_fraction,
        help="uniform background, fraction of full scale (%(default)s)",
    )
    cam.add_argument(
        "--glow-fraction",
        type=float,
        default=d.glow_fraction,
        help="peak of the uneven glow (%(default)s)",
    )
    cam.add_argument(
        "--wall-fraction",
        type=float,
        default=d.wall_fraction,
        help="peak of the wall lines (%(default)s)",
    )
    cam.add_argument(
        "--n-dust", type=int, default=d.n_dust, help="dust specks per recording (%(default)s)"
    )
    return p


def _shapes_from_file(path: Path):
    import numpy as np

    from sdt_pipeline.synth import BeadShapes, SynthInputError

    try:
        with np.load(path) as data:
            rpm = np.asarray(data["rpm"], dtype=float).ravel()
            contours = np.asarray(data["contours_rz_um"], dtype=float)
    except (OSError, ValueError, KeyError) as exc:
        raise SynthInputError(
            f"{path}: not an .npz with 'rpm' and 'contours_rz_um' ({exc})"
        ) from None
    if contours.ndim != 3 or contours.shape[0] != rpm.size:
        raise SynthInputError(f"{path}: 'contours_rz_um' must be (n_rpm, N, 2)")
    return BeadShapes(
        rpm=tuple(rpm.tolist()),
        contours_rz_um=tuple(contours),
        source="explicit",
        detail={"file": str(path)},
    )


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    from sdt_pipeline.synth import RenderSettings, SynthInputError, synthesize_bead

    settings = RenderSettings(
        pixel_size_um=args.pixel_size_um,
        frame_shape=tuple(args.frame_shape),
        refractive_index=args.refractive_index,
        axis=args.axis,
        capillary_diameter_um=args.capillary_diameter_um,
        psf_sigma_um=args.psf_sigma_um,
        bit_depth=args.bit_depth,
        full_well_e=args.full_well_e,
        read_noise_e=args.read_noise_e,
        bead_peak_fraction=args.peak_fraction,
        background_fraction=args.background_fraction,
        glow_fraction=args.glow_fraction,
        wall_fraction=args.wall_fraction,
        n_dust=args.n_dust,
    )
    shapes = _shapes_from_file(args.shapes) if args.shapes is not None else None
    if shapes is None:
        missing = [
            flag
            for flag, value in (
                ("--G0-Pa", args.G0_Pa),
                ("--Gamma-mN-m", args.Gamma_mN_m),
                ("--R0-um", args.R0_um),
                ("--rpm", args.rpm),
            )
            if value is None
        ]
        if missing:
            raise SynthInputError(f"missing {', '.join(missing)} (or give --shapes FILE.npz)")
    result = synthesize_bead(
        args.out_dir,
        rpm=args.rpm,
        G0_Pa=args.G0_Pa,
        Gamma_N_m=None if args.Gamma_mN_m is None else args.Gamma_mN_m * 1e-3,
        R0_um=args.R0_um,
        rho_bead_kg_m3=args.rho_bead,
        rho_fluid_kg_m3=args.rho_fluid,
        shapes=shapes,
        source=args.source,
        mesh=args.mesh,
        name=args.name,
        settings=settings,
        binning=args.binning,
        n_frames=args.frames,
        n_transient=args.transient,
        fmt=args.format,
        seed=args.seed,
        tilt_deg=args.tilt_deg,
        jitter_px=args.jitter_px,
        transient_offset_um=args.transient_offset_um,
        viscosity_Pa_s=args.viscosity_Pa_s,
        write_R0=not args.no_R0,
        R0_err_um=args.R0_err_um,
        allow_clipping=args.allow_clipping,
        overwrite=args.overwrite,
    )
    truth = result.truth
    beta = truth["beta"]
    print(
        f"{result.bead_dir}: {len(truth['recordings'])} recordings, shapes from "
        f"{truth['shape_source']}, R0 = {truth['R0_um']:.1f} um"
        + ("" if beta is None else f", beta = {beta:.4g}")
    )
    for rec in truth["recordings"]:
        alpha = "" if rec["alpha"] is None else f"alpha = {rec['alpha']:8.3f}  "
        print(
            f"  {rec['path']:<24} {rec['rpm']:>8g} rpm  {alpha}d = {rec['aspect_ratio']:.4f}  "
            f"offset = {rec['offset_um']:.2f} um"
        )
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-synth``; returns the exit code."""
    return run(_main, argv, PROG)
