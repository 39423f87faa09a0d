"""A synthetic run: one liquid drop recorded continuously while the speed is stepped, with the
instrument's log beside it.

The speed follows a schedule ``[(time_s, rpm), ...]`` (a step at each time, on the log's clock).
After each step the drop's L/D approaches the equilibrium of the new speed exponentially,
``L/D(t) = L/D_new + (L/D(t_step) − L/D_new) exp(−(t − t_step) / τ)`` (from rest, L/D = 1,
before the first entry); each frame is the exact rotating-drop profile of the drop's volume at
that L/D (:class:`solver.DropModel` at the ω that gives it), at the buoyancy offset of the
speed. The video's frame ``k`` is at log time ``start_s + k / fps``. The log samples the speed
every ``log_interval_s`` from 0 (or the schedule's first time) to past the video's end, with a
relative rpm noise, and a temperature with a drift and a noise. ``experiment.toml`` names the
run: ``[videos] "<name>_run.tif" = {rpm_log = "<name>_log.csv", start_s = ...}``.

``truth.json`` (``kind`` "drop", ``run``): Γ, radius, densities, ``relaxation_s``, the
schedule, ``recordings`` (per segment in the video, each analysed as a recording: ``rpm``,
``start_s``, ``end_s``, ``aspect_ratio``, the equilibrium L/D, ``step_in_video``), and
``frames``: per frame ``time_s``, ``rpm``, ``aspect_ratio``, ``temperature_C``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from sdt_pipeline import __version__
from sdt_pipeline.io import atomic_write_json, atomic_write_text
from sdt_pipeline.synth.drop import (
    check_fits,
    drop_contour_rz_um,
    drop_experiment_toml,
    render_drop_frame,
)
from sdt_pipeline.synth.drop_spec import DropSample
from sdt_pipeline.synth.files import EXPERIMENT_NAME, TRUTH_NAME, sample_folder, write_recording
from sdt_pipeline.synth.geometry import SynthInputError
from sdt_pipeline.synth.settings import binned_settings
from sdt_pipeline.synth.shapes import buoyancy_offset_um, omega_rad_s
from sdt_pipeline.synth.spec import SynthCamera
from solver.drop_model import DropModel

__all__ = ["LOG_STYLES", "log_samples", "log_text", "run_aspect_ratio", "synthesize_drop_run"]

#: How the log is written: a plain CSV, or a German-locale export (a preamble, ``;``, decimal
#: comma, other column names).
LOG_STYLES = ("csv", "excel-de")


def run_aspect_ratio(
    times_s: NDArray, schedule: list[tuple[float, float]], ratio_of_rpm, relaxation_s: float
) -> tuple[NDArray, NDArray]:
    """``(true rpm, L/D)`` at each time: the schedule's steps and the exponential approach."""
    steps = sorted((float(t), float(r)) for t, r in schedule)
    t = np.asarray(times_s, float)
    rpm, ratio = np.zeros_like(t), np.ones_like(t)
    level, before = 1.0, steps[0][0]
    for j, (t_j, r_j) in enumerate(steps):
        end = steps[j + 1][0] if j + 1 < len(steps) else math.inf
        final = float(ratio_of_rpm(r_j))
        inside = (t >= t_j) & (t < end)
        rpm[inside] = r_j
        ratio[inside] = final + (level - final) * np.exp(-(t[inside] - t_j) / relaxation_s)
        level = final + (level - final) * math.exp(-(min(end, 1e12) - t_j) / relaxation_s)
        before = min(before, t_j)
    rpm[t < before] = steps[0][1]
    return rpm, ratio


def log_text(times, rpm, temps, style: str) -> str:
    """The log file's text: one row per sample (``style``: :data:`LOG_STYLES`)."""
    if style == "csv":
        rows = ["time_s,rpm,temperature_C"]
        rows += [f"{a:.3f},{b:.2f},{c:.3f}" for a, b, c in zip(times, rpm, temps, strict=True)]
    else:
        rows = ["Messprotokoll SDT;;", "Geraet: synthetic;;", ""]
        rows += ["Zeit [s];Drehzahl [rpm];Temp [°C]"]
        rows += [
            f"{a:.3f};{b:.2f};{c:.3f}".replace(".", ",")
            for a, b, c in zip(times, rpm, temps, strict=True)
        ]
    return "\n".join(rows) + "\n"


def _omega_for(model: DropModel, ratio: float, omega_hi: float) -> float:
    """The ω at which the drop's equilibrium L/D is ``ratio`` (bisection; L/D rises with ω)."""
    lo, hi = 1e-3 * omega_hi, omega_hi
    while float(model.aspect_ratio(hi)) < ratio:
        hi *= 1.5
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if float(model.aspect_ratio(mid)) < ratio else (lo, mid)
    return math.sqrt(lo * hi)


def _render_frames(times, rpm, ratio, sample, model, *, settings, camera, imaging, jitter_px,
                   rng, omega_hi):  # fmt: skip
    """Every frame of the run and its truth record: the exact profile at each frame's L/D."""
    rows, cols = settings.frame_shape
    centre = np.array([(rows - 1) / 2.0, (cols - 1) / 2.0]) + rng.uniform(-0.5, 0.5, 2)
    frames, records = [], []
    for k, (t, r, q) in enumerate(zip(times, rpm, ratio, strict=True)):
        offset = float(
            buoyancy_offset_um(
                r, rho_bead_kg_m3=sample.rho_drop_kg_m3, rho_fluid_kg_m3=sample.rho_fluid_kg_m3
            )
        )
        contour, shape, _ = drop_contour_rz_um(
            Gamma_N_m=sample.Gamma_N_m, delta_rho_kg_m3=sample.delta_rho_kg_m3,
            radius_um=sample.radius_um, omega_rad_s=_omega_for(model, float(q), omega_hi),
        )  # fmt: skip
        c = centre + rng.normal(0.0, jitter_px, 2)
        if not camera.allow_clipping:
            check_fits(contour, c, offset, settings, camera.tilt_deg)
        frames.append(render_drop_frame(
            contour, imaging=imaging, settings=settings, centre_px_rc=(float(c[0]), float(c[1])),
            tilt_deg=camera.tilt_deg, offset_um=offset, rng=rng))  # fmt: skip
        records.append({"frame": k, "time_s": float(t), "rpm": float(r),
                        "aspect_ratio": float(shape.aspect_ratio)})  # fmt: skip
    return frames, records


def log_samples(times, schedule, interval_s, rpm_noise_rel, temperature, rng):
    """The log: every ``interval_s`` from 0 (or the schedule's start) to past the video's end,
    the rpm with its noise, the temperature ``(start, drift over the log, noise)``."""
    t0 = min(0.0, float(min(t for t, _ in schedule)))
    log_t = np.arange(t0, times[-1] + 2.5 * interval_s, interval_s)
    log_rpm, _ = run_aspect_ratio(log_t, schedule, lambda r: 1.0, 1.0)
    log_rpm = log_rpm * (1.0 + rpm_noise_rel * rng.normal(size=log_t.size))
    start, drift, noise = temperature
    ramp = drift * (log_t - log_t[0]) / max(np.ptp(log_t), 1e-9)
    return log_t, log_rpm, start + ramp + noise * rng.normal(size=log_t.size)


def synthesize_drop_run(
    out_dir: str | Path,
    *,
    schedule: list[tuple[float, float]],
    sample: DropSample,
    relaxation_s: float,
    fps: float,
    n_frames: int,
    start_s: float = 0.0,
    imaging: str = "fluorescence",
    camera: SynthCamera | None = None,
    log_interval_s: float = 1.0,
    rpm_noise_rel: float = 1e-3,
    temperature_C: float = 25.0,
    temperature_drift_C: float = 0.2,
    temperature_noise_C: float = 0.01,
    log_style: str = "csv",
    jitter_px: float = 0.3,
    name: str = "R1",
    seed: int = 0,
    overwrite: bool = False,
) -> dict:
    """Render a drop's run (one TIFF stack), its log, ``experiment.toml`` and ``truth.json``.

    Parameters
    ----------
    out_dir : path
        The ``video_dir``; the run goes to ``out_dir/name/``.
    schedule : list of (time_s, rpm)
        The speed steps on the log's clock.
    sample : DropSample
        The drop (constant Γ), the fluid.
    relaxation_s : float
        τ of the shape's exponential approach after each step.
    fps, n_frames, start_s : float, int, float
        Frame rate, frames, and the log time of the first frame.
    imaging, camera, jitter_px, seed : optional
        As :func:`~sdt_pipeline.synth.synthesize_drop` (the frames' bit depth is the camera's).
    log_interval_s, rpm_noise_rel : float, optional
        The log's sampling interval and relative rpm noise (1 σ).
    temperature_C, temperature_drift_C, temperature_noise_C : float, optional
        The logged temperature: start, change over the log, noise (1 σ).
    log_style : {"csv", "excel-de"}, optional
        See :data:`LOG_STYLES`.
    name, overwrite : optional
        The folder's name, and whether a used one may be written into.

    Returns
    -------
    dict
        The content of ``truth.json``.
    """
    if not (relaxation_s > 0 and fps > 0 and int(n_frames) >= 1 and schedule):
        raise SynthInputError("a run needs a schedule, relaxation_s > 0, fps > 0, n_frames >= 1")
    if log_style not in LOG_STYLES:
        raise SynthInputError(f"log_style: expected one of {LOG_STYLES}, got {log_style!r}")
    camera = camera if camera is not None else SynthCamera()
    s = binned_settings(camera.settings, camera.binning)
    seeds = np.random.SeedSequence(seed).spawn(3)
    rng, log_rng = np.random.default_rng(seeds[0]), np.random.default_rng(seeds[1])
    model = DropModel(sample.Gamma_N_m, sample.delta_rho_kg_m3, sample.radius_um * 1e-6)
    times = start_s + np.arange(int(n_frames)) / fps
    rpm, ratio = run_aspect_ratio(
        times, schedule, lambda r: model.aspect_ratio(omega_rad_s(r)), relaxation_s
    )
    folder = sample_folder(out_dir, name, overwrite=overwrite)
    omega_hi = 2.0 * float(omega_rad_s(max(r for _, r in schedule)))
    frames, records = _render_frames(
        times, rpm, ratio, sample, model, settings=s, camera=camera, imaging=imaging,
        jitter_px=jitter_px, rng=rng, omega_hi=omega_hi,
    )  # fmt: skip
    video = write_recording(folder / f"{name}_run", np.stack(frames), fmt="tiff")
    log_t, log_rpm, temps = log_samples(
        times, schedule, log_interval_s, rpm_noise_rel,
        (temperature_C, temperature_drift_C, temperature_noise_C), log_rng,
    )  # fmt: skip
    log_name = f"{name}_log.csv"
    atomic_write_text(folder / log_name, log_text(log_t, log_rpm, temps, log_style))
    for rec in records:
        rec["temperature_C"] = float(np.interp(rec["time_s"], log_t, temps))
    toml = drop_experiment_toml(
        settings=s, imaging=imaging, fps=fps, rho_drop_kg_m3=sample.rho_drop_kg_m3,
        rho_fluid_kg_m3=sample.rho_fluid_kg_m3, videos={},
    )  # fmt: skip
    toml += f'"{video.name}" = {{rpm_log = "{log_name}", start_s = {float(start_s)!r}}}\n'
    atomic_write_text(folder / EXPERIMENT_NAME, toml)
    truth = _truth(sample, schedule, relaxation_s, times, records, model, locals_=dict(
        name=name, fps=fps, start_s=start_s, imaging=imaging, seed=seed, video=video.name,
        log=log_name, settings=s.to_dict(), rpm_noise_rel=rpm_noise_rel,
        log_interval_s=log_interval_s))  # fmt: skip
    atomic_write_json(folder / TRUTH_NAME, truth)
    return truth


def _truth(sample, schedule, tau, times, records, model, locals_: dict) -> dict:
    steps = sorted((float(t), float(r)) for t, r in schedule)
    segments = []
    for j, (t_j, r_j) in enumerate(steps):
        end = steps[j + 1][0] if j + 1 < len(steps) else math.inf
        if end < times[0] or t_j > times[-1]:
            continue
        segments.append({
            "rpm": r_j, "start_s": t_j, "end_s": min(end, float(times[-1])),
            "aspect_ratio": float(model.aspect_ratio(omega_rad_s(r_j))),
            "step_in_video": bool(t_j > times[0]),
        })  # fmt: skip
    return {
        "synthetic": True,
        "generator": f"sdt_pipeline.synth (sdt-pipeline {__version__})",
        "kind": "drop",
        "run": True,
        "drop": locals_["name"],
        "Gamma_mN_m": 1e3 * sample.Gamma_N_m,
        "Gamma_N_m": sample.Gamma_N_m,
        "radius_um": float(sample.radius_um),
        "rho_drop_kg_m3": float(sample.rho_drop_kg_m3),
        "rho_fluid_kg_m3": float(sample.rho_fluid_kg_m3),
        "delta_rho_kg_m3": float(sample.delta_rho_kg_m3),
        "relaxation_s": float(tau),
        "schedule": [list(p) for p in steps],
        **{k: v for k, v in locals_.items() if k != "name"},
        "recordings": segments,  # one per segment in the video, each analysed as a recording
        "frames": records,
    }
