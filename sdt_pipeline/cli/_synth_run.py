"""``sdt-synth --kind drop --schedule T:RPM ...``: a drop's run (one recording with speed
steps and the instrument's log; :mod:`sdt_pipeline.synth.run`)."""

from __future__ import annotations

import argparse

from sdt_pipeline.synth import DropSample, SynthCamera, SynthInputError
from sdt_pipeline.synth.run import LOG_STYLES, synthesize_drop_run

__all__ = ["add_run_arguments", "print_run_summary", "synthesize_run"]


def _step(text: str) -> tuple[float, float]:
    try:
        time_s, rpm = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected TIME_S:RPM, got {text!r}") from None
    return time_s, rpm


def add_run_arguments(run: argparse._ArgumentGroup) -> None:
    """The options of a run (``--schedule`` makes one)."""
    run.add_argument(
        "--schedule", type=_step, nargs="+", metavar="T:RPM",
        help="one recording whose speed steps to RPM at each log time T (s): a run",
    )  # fmt: skip
    run.add_argument("--shape-relaxation-s", type=float, default=2.0,
                     help="τ of the shape's approach after each step (2 s)")  # fmt: skip
    run.add_argument("--run-start-s", type=float, default=0.0,
                     help="log time of the video's first frame (0)")  # fmt: skip
    run.add_argument("--log-rpm-noise", type=float, default=1e-3,
                     help="relative rpm noise of the 1 Hz log (0.001)")  # fmt: skip
    run.add_argument("--temperature-drift-C", type=float, default=0.2,
                     help="change of the logged temperature over the log (0.2 °C)")  # fmt: skip
    run.add_argument("--log-style", choices=LOG_STYLES, default="csv", help="(%(default)s)")


def synthesize_run(args: argparse.Namespace, camera: SynthCamera, name: str) -> dict:
    """Render the run the options describe with ``camera`` (the options' camera, as a single
    drop's); its truth."""
    if args.fps is None:
        raise SynthInputError("--schedule: a run needs --fps")
    if args.rpm is not None:
        raise SynthInputError("--rpm: a run's speeds come from --schedule")
    unused = (
        ("--rim", args.rim),
        ("--Gamma-final-mN-m", args.Gamma_final_mN_m),
        ("--relaxation-s", args.relaxation_s),
        ("--wobble-deg", args.wobble_deg or None),
    )
    if given := [flag for flag, value in unused if value is not None]:
        raise SynthInputError(f"{', '.join(given)}: not drawn in a run (--schedule); leave out")
    return synthesize_drop_run(
        args.out_dir,
        schedule=list(args.schedule),
        sample=DropSample(args.Gamma_mN_m * 1e-3, args.radius_um, args.rho_drop, args.rho_fluid),
        relaxation_s=args.shape_relaxation_s,
        fps=args.fps,
        n_frames=args.frames,
        start_s=args.run_start_s,
        imaging=args.imaging,
        camera=camera,
        rpm_noise_rel=args.log_rpm_noise,
        temperature_drift_C=args.temperature_drift_C,
        log_style=args.log_style,
        jitter_px=args.jitter_px,
        name=name,
        seed=args.seed,
        overwrite=args.overwrite,
    )


def print_run_summary(truth: dict) -> None:
    """What was written (the CLI prints; the library does not)."""
    print(
        f"{truth['video']}: a run of a drop ({truth['imaging']}), Gamma = "
        f"{truth['Gamma_mN_m']:.4g} mN/m, tau = {truth['relaxation_s']:g} s, log {truth['log']}"
    )
    for seg in truth["recordings"]:
        print(f"  {seg['start_s']:>7g} s  {seg['rpm']:>8g} rpm  L/D = {seg['aspect_ratio']:.4f}")
