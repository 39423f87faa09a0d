"""`sdt-synth`: Render synthetic SDT recordings of a bead with known G0 and Gamma, or of a liquid
drop with known Gamma (``--kind drop``)."""

from __future__ import annotations

import argparse
import contextlib
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from sdt_pipeline.cli import synth_gel as gel
from sdt_pipeline.cli._common import EXIT_OK, exit_process, law_param, make_parser, run
from sdt_pipeline.cli._synth_run import add_run_arguments, print_run_summary, synthesize_run
from sdt_pipeline.synth import (
    FORMATS,
    IMAGING_MODES,
    RIM_MODELS,
    SHAPE_SOURCES,
    BacklitCamera,
    BeadShapes,
    DropSample,
    RecordingTiming,
    RenderSettings,
    SynthBead,
    SynthCamera,
    SynthDrop,
    SynthInputError,
    SynthOutput,
    SynthSample,
    synthesize,
    synthesize_drop,
)
from solver.laws import LAWS

PROG = "sdt-synth"

EPILOG = """\
The bead's recordings go to OUT_DIR/NAME/ (one per rpm) with experiment.toml (read by
sdt-analyze) and truth.json (G0, Gamma, alpha, beta, d per rpm, R0, offsets, settings, seed,
shape source). Run it once per bead with the same OUT_DIR to make a multi-bead video_dir.

example:
  sdt-synth demo/ --name B1 --G0-Pa 12 --Gamma-mN-m 30 --R0-um 800 \\
      --rpm 6000 9000 12000 15000 --binning 2 --frames 6 --transient 2 --seed 1

A liquid drop (--kind drop) goes to OUT_DIR/NAME/ (D1) the same way, its shape the exact
rotating-drop profile; truth.json has kind, Gamma (or its time law), radius, densities, imaging
and L/D per rpm. With --Gamma-final-mN-m and --relaxation-s, Gamma relaxes exponentially from
--Gamma-mN-m (frames 1/fps apart, recordings back to back):
  sdt-synth demo/ --kind drop --Gamma-mN-m 0.05 --radius-um 300 --rho-drop 800 \\
      --rho-fluid 1000 --rpm 4000 6000 8000 --imaging brightfield --frames 6 --fps 2

A run (--kind drop --schedule T:RPM ...) is one TIFF stack whose speed steps at the log times
T, the shape approaching each new equilibrium exponentially (--shape-relaxation-s), with the
instrument's 1 Hz log (rpm noise, temperature) and the video starting at --run-start-s:
  sdt-synth demo/ --kind drop --name R1 --Gamma-mN-m 1.5 --radius-um 250 --rho-drop 730 \
      --schedule 0:8000 20:10000 40:12000 --fps 2 --frames 100 --run-start-s 12 --format tiff
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sdt-synth``."""
    p = make_parser(PROG, "Render synthetic SDT recordings of a bead with known G0 and Gamma.")
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = EPILOG + gel.GEL_EPILOG
    p.add_argument("out_dir", metavar="OUT_DIR", type=Path, help="video_dir to write into")
    p.add_argument(
        "--kind", choices=("bead", "drop"), default="bead", help="an elastic bead or a liquid drop"
    )
    p.add_argument("--name", help="folder and file prefix (B1; D1 for --kind drop)")
    _add_bead_arguments(p.add_argument_group("bead and fluid"))
    _add_drop_arguments(p.add_argument_group("liquid drop (--kind drop)"))
    _add_recording_arguments(p.add_argument_group("recordings"))
    _add_camera_arguments(p.add_argument_group("optics and camera (before binning)"))
    add_run_arguments(p.add_argument_group("a run: one recording with speed steps (--kind drop)"))
    gel.add_gel_arguments(p.add_argument_group("a gel whose G0 changes: one recording, one speed"))
    return p


def _add_bead_arguments(bead: argparse._ArgumentGroup) -> None:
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
        "--law", choices=tuple(LAWS), default="neo-hookean", help="strain-energy law (neo-hookean)"
    )
    bead.add_argument(
        "--law-param",
        type=law_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="law parameter (mooney-rivlin: c2; gent: Jm); repeatable",
    )
    bead.add_argument(
        "--viscosity-Pa-s",
        type=float,
        help="outer fluid viscosity for the buoyancy offset (default: inviscid limit)",
    )


def _add_recording_arguments(rec: argparse._ArgumentGroup) -> None:
    rec.add_argument("--frames", type=int, default=6, help="frames per recording (6)")
    rec.add_argument("--transient", type=int, help="transient frames first (2; beads only)")
    rec.add_argument("--format", choices=FORMATS, default="png", help="png folders, tiff, avi")
    rec.add_argument("--seed", type=int, default=0, help="random seed (0)")
    rec.add_argument("--tilt-deg", type=float, default=0.0, help="tilt of the axis (0)")
    rec.add_argument("--jitter-px", type=float, default=0.3, help="centre jitter (0.3 px)")
    rec.add_argument(
        "--transient-offset-um", type=float, default=20.0, help="extra transient offset (20)"
    )
    rec.add_argument("--no-R0", action="store_true", help="leave R0_um out of experiment.toml")
    rec.add_argument("--R0-err-um", type=float, help="R0_err_um written with R0_um")
    rec.add_argument("--allow-clipping", action="store_true", help="let the sample leave the frame")
    rec.add_argument(
        "--overwrite", action="store_true", help="write into an existing, non-empty bead folder"
    )


def _add_drop_arguments(drop: argparse._ArgumentGroup) -> None:
    drop.add_argument("--radius-um", type=float, help="volume-equivalent radius of the drop (µm)")
    drop.add_argument("--rho-drop", type=float, help="kg/m3 (lighter than --rho-fluid)")
    drop.add_argument(
        "--imaging", choices=IMAGING_MODES, default="fluorescence", help="(%(default)s)"
    )
    drop.add_argument(
        "--Gamma-final-mN-m", type=float, help="Gamma relaxes from --Gamma-mN-m to this value"
    )
    drop.add_argument("--relaxation-s", type=float, help="time constant of that relaxation (s)")
    drop.add_argument("--fps", type=float, help="frame rate (needed with a relaxation)")
    drop.add_argument("--wobble-deg", type=float, default=0.0, help="axis wobble per frame (0)")
    bl = drop.add_argument
    bl(
        "--rim",
        choices=RIM_MODELS,
        help="backlit: the camera-like model (synth.backlit_camera) with this rim",
    )
    for flag, field, kind in BACKLIT_CAMERA_OPTIONS:
        bl(flag, dest=field, type=kind, help=f"with --rim: BacklitCamera.{field}")


# The camera-like backlit model's options (with --rim): flag, BacklitCamera field, type.
BACKLIT_CAMERA_OPTIONS = (
    ("--rim-width-px", "rim_width_px", float),
    ("--edge-level", "edge_level", float),
    ("--core-level", "core_level", float),
    ("--lens-spot", "lens_spot", float),
    ("--gamma", "gamma", float),
    ("--vignetting", "vignetting", float),
    ("--illumination-fraction", "illumination_fraction", float),
    ("--satellite-radius-um", "satellite_radius_um", float),
    ("--satellite-gap-um", "satellite_gap_um", float),
    ("--supersample", "supersample", int),
)


def _backlit_look(args: argparse.Namespace) -> BacklitCamera | None:
    """The camera-like backlit look of ``--rim`` and its options (None without ``--rim``)."""
    given = {
        f: getattr(args, f) for _, f, _ in BACKLIT_CAMERA_OPTIONS if getattr(args, f) is not None
    }
    if args.rim is None:
        if given:
            raise SynthInputError(f"{', '.join(sorted(given))}: need --rim (the camera-like model)")
        return None
    if args.imaging != "brightfield":
        raise SynthInputError("--rim: for --imaging brightfield")
    return BacklitCamera(rim=args.rim, **given)


# The camera options: flag, the RenderSettings field it sets (default: the field's), and the
# other add_argument keywords.
CAMERA_OPTIONS: tuple[tuple[str, str, dict[str, object]], ...] = (
    ("--pixel-size-um", "pixel_size_um", {"type": float, "help": "along the axis (%(default)s)"}),
    (
        "--frame-shape",
        "frame_shape",
        {
            "type": int,
            "nargs": 2,
            "metavar": ("ROWS", "COLS"),
            "help": "frame size in pixels (%(default)s)",
        },
    ),
    (
        "--refractive-index",
        "refractive_index",
        {"type": float, "help": "of the outer fluid: magnification across the axis (%(default)s)"},
    ),
    ("--axis", "axis", {"choices": ("horizontal", "vertical"), "help": "(%(default)s)"}),
    (
        "--capillary-diameter-um",
        "capillary_diameter_um",
        {"type": float, "help": "inner diameter: where the wall lines are (%(default)s)"},
    ),
    ("--psf-sigma-um", "psf_sigma_um", {"type": float, "help": "Gaussian PSF (%(default)s)"}),
    ("--bit-depth", "bit_depth", {"type": int, "choices": (8, 16), "help": "(%(default)s)"}),
    (
        "--full-well-e",
        "full_well_e",
        {"type": float, "help": "electrons at full scale: sets the photon noise (%(default)s)"},
    ),
    ("--read-noise-e", "read_noise_e", {"type": float, "help": "electrons rms (%(default)s)"}),
    (
        "--peak-fraction",
        "bead_peak_fraction",
        {
            "type": float,
            "metavar": "PEAK_FRACTION",
            "help": "signal of a 2 R0 path, fraction of full scale; > 1 saturates (%(default)s)",
        },
    ),
    (
        "--background-fraction",
        "background_fraction",
        {"type": float, "help": "uniform background, fraction of full scale (%(default)s)"},
    ),
    (
        "--glow-fraction",
        "glow_fraction",
        {"type": float, "help": "peak of the uneven glow (%(default)s)"},
    ),
    (
        "--wall-fraction",
        "wall_fraction",
        {"type": float, "help": "peak of the wall lines (%(default)s)"},
    ),
    ("--n-dust", "n_dust", {"type": int, "help": "dust specks per recording (%(default)s)"}),
)


def _add_camera_arguments(cam: argparse._ArgumentGroup) -> None:
    cam.add_argument("--binning", type=int, default=1, help="camera binning (1)")
    defaults = RenderSettings()
    for flag, field, kwargs in CAMERA_OPTIONS:
        cam.add_argument(flag, dest=field, default=getattr(defaults, field), **kwargs)


def _render_settings(args: argparse.Namespace) -> RenderSettings:
    """The camera options as :class:`RenderSettings` (before binning)."""
    values = {field: getattr(args, field) for _flag, field, _kwargs in CAMERA_OPTIONS}
    values["frame_shape"] = tuple(values["frame_shape"])
    return RenderSettings(**values)


def _shapes_from_file(path: Path) -> BeadShapes:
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


def _check_model_inputs(args: argparse.Namespace) -> None:
    """Without --shapes, the model needs the bead's parameters and the speeds."""
    required = (
        ("--G0-Pa", args.G0_Pa),
        ("--Gamma-mN-m", args.Gamma_mN_m),
        ("--R0-um", args.R0_um),
        ("--rpm", args.rpm),
    )
    missing = [flag for flag, value in required if value is None]
    if missing:
        raise SynthInputError(f"missing {', '.join(missing)} (or give --shapes FILE.npz)")


def _print_summary(result: SynthBead) -> None:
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


@contextlib.contextmanager
def _removed_on_failure(out_dir: Path, name: str) -> Iterator[None]:
    """Remove the bead folder (and the folders above it) this command created when it fails, so
    that a failed run leaves no empty or half-written bead behind; a folder that held files
    before is left alone."""
    bead_dir = out_dir / name
    existed = bead_dir.exists()
    was_empty = existed and bead_dir.is_dir() and not any(bead_dir.iterdir())
    new_parents = [p for p in (out_dir, *out_dir.parents) if not p.exists()]
    try:
        yield
    except BaseException:
        if not existed and bead_dir.is_dir():
            shutil.rmtree(bead_dir, ignore_errors=True)
        elif was_empty:  # back to the empty folder it was
            for child in bead_dir.iterdir():
                if child.is_dir():
                    shutil.rmtree(child, ignore_errors=True)
                else:
                    child.unlink(missing_ok=True)
        for folder in new_parents:  # deepest first
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


def _camera(args: argparse.Namespace, settings: RenderSettings) -> SynthCamera:
    """The camera the options describe (a bead's, a drop's and a gel's alike)."""
    return SynthCamera(
        settings=settings,
        binning=args.binning,
        tilt_deg=args.tilt_deg,
        allow_clipping=args.allow_clipping,
    )


def _drop_main(args: argparse.Namespace, settings: RenderSettings) -> int:
    """``--kind drop``: one drop's recordings (the bead-only options are refused)."""
    bead_only = (
        ("--G0-Pa", args.G0_Pa),
        ("--R0-um", args.R0_um),
        ("--shapes", args.shapes),
        ("--transient", args.transient),
        ("--viscosity-Pa-s", args.viscosity_Pa_s),
        ("--G0-final-Pa", args.G0_final_Pa),
    )
    given = [flag for flag, value in bead_only if value is not None]
    if given:
        raise SynthInputError(f"{', '.join(given)}: for beads, not with --kind drop")
    required = (
        ("--Gamma-mN-m", args.Gamma_mN_m),
        ("--radius-um", args.radius_um),
        ("--rho-drop", args.rho_drop),
        ("--rpm", args.rpm if args.schedule is None else args.schedule),
    )
    missing = [flag for flag, value in required if value is None]
    if missing:
        raise SynthInputError(f"--kind drop: missing {', '.join(missing)}")
    name = args.name or "D1"
    if args.schedule is not None:
        with _removed_on_failure(args.out_dir, name):
            print_run_summary(synthesize_run(args, _camera(args, settings), name))
        return EXIT_OK
    with _removed_on_failure(args.out_dir, name):
        result = _synthesize_drop(args, settings, name)
    _print_drop_summary(result)
    return EXIT_OK


def _synthesize_drop(args: argparse.Namespace, settings: RenderSettings, name: str) -> SynthDrop:
    final = args.Gamma_final_mN_m
    return synthesize_drop(
        args.out_dir,
        rpm=args.rpm,
        sample=DropSample(
            Gamma_N_m=args.Gamma_mN_m * 1e-3,
            radius_um=args.radius_um,
            rho_drop_kg_m3=args.rho_drop,
            rho_fluid_kg_m3=args.rho_fluid,
            Gamma_final_N_m=None if final is None else final * 1e-3,
            relaxation_s=args.relaxation_s,
        ),
        imaging=args.imaging,
        camera=_camera(args, settings),
        look=_backlit_look(args),
        n_frames=args.frames,
        fps=args.fps,
        jitter_px=args.jitter_px,
        wobble_deg=args.wobble_deg,
        name=name,
        fmt=args.format,
        seed=args.seed,
        overwrite=args.overwrite,
    )


def _print_drop_summary(result: SynthDrop) -> None:
    truth = result.truth
    law = truth["Gamma_law"]
    gamma = (
        f"Gamma = {truth['Gamma_mN_m']:.4g} mN/m"
        if law is None
        else f"Gamma {law['Gamma0_mN_m']:.4g} -> {law['Gamma_inf_mN_m']:.4g} mN/m "
        f"(tau = {law['tau_s']:g} s)"
    )
    print(
        f"{result.drop_dir}: {len(truth['recordings'])} recordings of a drop "
        f"({truth['imaging']}), {gamma}, radius {truth['radius_um']:.1f} um"
    )
    for rec in truth["recordings"]:
        print(
            f"  {rec['path']:<24} {rec['rpm']:>8g} rpm  L/D = {rec['aspect_ratio']:.4f}  "
            f"offset = {rec['offset_um']:.2f} um"
        )


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    settings = _render_settings(args)
    if args.kind == "drop":
        return _drop_main(args, settings)
    if args.G0_final_Pa is not None:  # a gel whose modulus changes
        with _removed_on_failure(args.out_dir, args.name or "G1"):
            gel.print_gel_summary(gel.synthesize_gel_bead(args, _camera(args, settings)))
        return EXIT_OK
    drop_only = (("--radius-um", args.radius_um), ("--rho-drop", args.rho_drop))
    drop_only += (("--Gamma-final-mN-m", args.Gamma_final_mN_m), ("--fps", args.fps))
    given = [flag for flag, value in drop_only if value is not None]
    if given:
        raise SynthInputError(f"{', '.join(given)}: for --kind drop")
    shapes = _shapes_from_file(args.shapes) if args.shapes is not None else None
    if shapes is None:
        _check_model_inputs(args)
    with _removed_on_failure(args.out_dir, args.name or "B1"):
        result = _synthesize(args, settings, shapes)
    _print_summary(result)
    return EXIT_OK


def _synthesize(
    args: argparse.Namespace, settings: RenderSettings, shapes: BeadShapes | None
) -> SynthBead:
    return synthesize(
        args.out_dir,
        rpm=args.rpm,
        shapes=shapes,
        source=args.source,
        mesh=args.mesh,
        seed=args.seed,
        sample=SynthSample(
            G0_Pa=args.G0_Pa,
            Gamma_N_m=None if args.Gamma_mN_m is None else args.Gamma_mN_m * 1e-3,
            R0_um=args.R0_um,
            rho_bead_kg_m3=args.rho_bead,
            rho_fluid_kg_m3=args.rho_fluid,
            viscosity_Pa_s=args.viscosity_Pa_s,
            law=args.law,
            law_params=dict(args.law_param),
        ),
        camera=_camera(args, settings),
        timing=RecordingTiming(
            n_frames=args.frames,
            n_transient=2 if args.transient is None else args.transient,
            jitter_px=args.jitter_px,
            transient_offset_um=args.transient_offset_um,
        ),
        output=SynthOutput(
            name=args.name or "B1",
            fmt=args.format,
            write_R0=not args.no_R0,
            R0_err_um=args.R0_err_um,
            overwrite=args.overwrite,
        ),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sdt-synth``; returns the exit code."""
    return run(_main, argv, PROG)


def console() -> NoReturn:
    """The ``sdt-synth`` program: :func:`main` on the command line, then the process ends
    (:func:`~sdt_pipeline.cli._common.exit_process`)."""
    exit_process(main())
