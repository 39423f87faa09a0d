"""A synthetic gel whose modulus changes in time: one long recording at one fixed speed.

A gel that is still setting (or swelling, degrading) has a shear modulus ``G0(t)`` that
changes over minutes; at a fixed speed its outline follows (α = Δρ R0² ω² / G0 falls as G0
rises, β = Γ/(G0 R0) with it). :class:`GelSetting` gives ``G0(t)``: a linear ramp from
``G0_start_Pa`` at the first frame to ``G0_end_Pa`` at the last, or an exponential setting
curve ``G0(t) = G0_end + (G0_start − G0_end) exp(−t/τ)``; equal ends make a steady gel. The
setting is slow against the shape's relaxation (seconds), so each frame is the equilibrium
shape at its own G0 (:func:`~sdt_pipeline.synth.shapes.bead_shapes` of the forward model; the
model table by default, one DOLFINx continuation per frame with ``source="fe"``), at the speed's
buoyancy offset, the centre jittering from frame to frame, the same dust in every frame.

Frame ``k`` is at ``t = k / fps``; ``experiment.toml`` states ``[optics] fps`` so that the
analysis puts its windows on that time axis. ``truth.json`` is a bead's (``bead``, ``Gamma``,
``R0_um``, densities, ``rpm`` of one speed, ``recordings``) with ``G0_Pa`` null (no single
value) and ``gel``: the law of ``G0(t)`` and ``frames``, per frame ``time_s``, ``G0_Pa``,
``alpha``, ``beta``, ``aspect_ratio`` and the centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from sdt_pipeline import __version__
from sdt_pipeline.io import atomic_write_json, atomic_write_text
from sdt_pipeline.synth.files import (
    EXPERIMENT_NAME,
    FORMATS,
    TRUTH_NAME,
    experiment_toml,
    recorded_settings,
    recording_name,
    sample_folder,
    write_recording,
)
from sdt_pipeline.synth.geometry import SynthInputError, contour_profile
from sdt_pipeline.synth.render import random_dust, render_frame
from sdt_pipeline.synth.run import log_samples, log_text
from sdt_pipeline.synth.shapes import (
    bead_shapes,
    buoyancy_offset_um,
    dimensionless_load,
    omega_rad_s,
)
from sdt_pipeline.synth.spec import SynthBead, SynthCamera

__all__ = ["GEL_RAMPS", "GelSetting", "synthesize_gel", "truth_G0_of_window"]

#: How G0 changes: a straight line between the ends, or an exponential approach to the end.
GEL_RAMPS = ("linear", "exponential")


@dataclass(frozen=True)
class GelSetting:
    """``G0(t)`` of a gel (``t`` in s from the first frame).

    Attributes
    ----------
    G0_start_Pa : float
        G0 at ``t = 0``.
    G0_end_Pa : float
        ``"linear"``: G0 at the last frame (``duration_s``); ``"exponential"``: the asymptote.
    ramp : {"linear", "exponential"}
    tau_s : float or None
        The exponential's time constant (required for ``"exponential"``).
    """

    G0_start_Pa: float
    G0_end_Pa: float
    ramp: str = "linear"
    tau_s: float | None = None

    def __post_init__(self) -> None:
        if self.ramp not in GEL_RAMPS:
            raise SynthInputError(f"gel ramp: expected one of {GEL_RAMPS}, got {self.ramp!r}")
        if not (self.G0_start_Pa > 0 and self.G0_end_Pa > 0):
            raise SynthInputError("gel: G0 at the start and at the end must be > 0 Pa")
        if self.ramp == "exponential" and not (self.tau_s is not None and self.tau_s > 0):
            raise SynthInputError("gel: an exponential setting curve needs tau_s > 0 (--G0-tau-s)")

    def G0_at(self, t_s: ArrayLike, duration_s: float) -> NDArray:
        """G0 (Pa) at the times ``t_s``; ``duration_s``: the time of the last frame."""
        t = np.asarray(t_s, dtype=float)
        a, b = self.G0_start_Pa, self.G0_end_Pa
        if self.ramp == "linear":
            return a + (b - a) * t / duration_s if duration_s > 0 else np.full_like(t, a)
        return b + (a - b) * np.exp(-t / float(self.tau_s))

    def to_dict(self, duration_s: float) -> dict:
        """The law for ``truth.json``, with its mean rate over the recording (Pa/min)."""
        ends = self.G0_at([0.0, duration_s], duration_s)
        rate = (ends[1] - ends[0]) / duration_s * 60.0 if duration_s > 0 else 0.0
        return {
            "ramp": self.ramp,
            "G0_start_Pa": float(self.G0_start_Pa),
            "G0_end_Pa": float(self.G0_end_Pa),
            "tau_s": self.tau_s,
            "mean_rate_Pa_min": float(rate),
        }


def _frame_shapes(G0s, *, rpm, Gamma_N_m, R0_um, rho, source, law, law_params):
    """Each frame's equilibrium contour (µm), α and β at its own G0."""
    contours, alphas, betas = [], [], []
    for G0 in G0s:
        shapes = bead_shapes(
            [rpm], G0_Pa=float(G0), Gamma_N_m=Gamma_N_m, R0_um=R0_um, rho_bead_kg_m3=rho[0],
            rho_fluid_kg_m3=rho[1], source=source, law=law, law_params=law_params,
        )  # fmt: skip
        alpha, beta = dimensionless_load(
            [rpm], G0_Pa=float(G0), Gamma_N_m=Gamma_N_m, R0_um=R0_um, rho_bead_kg_m3=rho[0],
            rho_fluid_kg_m3=rho[1],
        )  # fmt: skip
        contours.append(shapes.contours_rz_um[0])
        alphas.append(float(alpha[0]))
        betas.append(float(beta))
    return contours, alphas, betas, shapes.source, shapes.detail


def _render(contours, *, settings, camera, offset_um, jitter_px, rng, allow_clipping):
    """The frames (uint) and each frame's centre: the footprint of the extreme shapes is kept
    inside the frame and out of the dust."""
    rows, cols = settings.frame_shape
    base = np.array([(rows - 1) / 2.0, (cols - 1) / 2.0]) + rng.uniform(-0.5, 0.5, 2)
    footprint = np.zeros(settings.frame_shape, dtype=bool)
    for c in (contours[0], contours[-1]):
        footprint |= render_frame(
            c, settings=settings, centre_px_rc=tuple(base), tilt_deg=camera.tilt_deg,
            offset_um=offset_um, exact=True,
        ) > 0  # fmt: skip
    edge = footprint[0].any() or footprint[-1].any() or footprint[:, 0].any()
    if not allow_clipping and (edge or footprint[:, -1].any()):
        raise SynthInputError(
            f"the gel bead does not fit in the {rows} x {cols} px frame at "
            f"{settings.pixel_size_um} µm/px; use a larger frame, smaller pixels or allow_clipping"
        )
    dust = random_dust(settings, rng, avoid_mask=footprint)
    frames, centres = [], []
    for c in contours:
        centre = base + rng.normal(0.0, jitter_px, 2) if jitter_px > 0 else base.copy()
        frames.append(render_frame(
            c, settings=settings, centre_px_rc=tuple(centre), tilt_deg=camera.tilt_deg,
            offset_um=offset_um, dust_px_rc=dust, rng=rng,
        ))  # fmt: skip
        centres.append(centre)
    return np.stack(frames), centres


def synthesize_gel(
    out_dir: str | Path,
    *,
    rpm: float,
    gel: GelSetting,
    Gamma_N_m: float,
    R0_um: float,
    fps: float,
    n_frames: int,
    rho_bead_kg_m3: float = 997.0,
    rho_fluid_kg_m3: float = 1900.0,
    source: str = "table",
    law: str = "neo-hookean",
    law_params: Mapping[str, float] | None = None,
    camera: SynthCamera | None = None,
    jitter_px: float = 0.3,
    name: str = "G1",
    fmt: str = "tiff",
    seed: int = 0,
    log_interval_s: float | None = None,
    start_s: float = 0.0,
    overwrite: bool = False,
) -> SynthBead:
    """Render one recording of a gel bead whose G0 changes (see the module docstring).

    Parameters
    ----------
    out_dir : str or Path
        The ``video_dir``; the bead's files go to ``out_dir/name/``.
    rpm, gel : float, GelSetting
        The one fixed speed; ``G0(t)``.
    Gamma_N_m, R0_um, rho_bead_kg_m3, rho_fluid_kg_m3 : float
        The bead's interfacial energy (constant), rest radius and the densities.
    fps, n_frames : float, int
        Frame rate and number of frames (frame ``k`` at ``k / fps``).
    source, law, law_params : optional
        The shapes' model (:func:`~sdt_pipeline.synth.shapes.bead_shapes`; ``"fe"`` solves
        every frame) and the strain-energy law.
    camera, jitter_px : optional
        The camera (optics, binning, tilt, clipping) and the centre's jitter (px, 1 σ).
    name, fmt, seed, overwrite : optional
        Folder name, recording format, seed of all randomness, write into a used folder.
    log_interval_s, start_s : float, optional
        With an interval: the instrument's log beside the video (``<name>_log.csv``: the rpm
        with a 0.1 % noise, a steady temperature), the video ``<name>_run`` a run of one
        speed whose frame 0 is at log time ``start_s``.

    Returns
    -------
    SynthBead
        The folder, ``truth.json``'s content and the per-frame truth table.
    """
    _check(rpm, fps, n_frames, fmt)
    camera = camera if camera is not None else SynthCamera()
    s = recorded_settings(camera.settings, camera.binning, fmt)
    times = np.arange(int(n_frames)) / float(fps)
    duration = float(times[-1])
    G0s = gel.G0_at(times, duration)
    rho = (float(rho_bead_kg_m3), float(rho_fluid_kg_m3))
    contours, alphas, betas, chosen, detail = _frame_shapes(
        G0s, rpm=float(rpm), Gamma_N_m=Gamma_N_m, R0_um=R0_um, rho=rho, source=source,
        law=law, law_params=dict(law_params or {}),
    )  # fmt: skip
    offset = float(
        buoyancy_offset_um(rpm, rho_bead_kg_m3=rho[0], rho_fluid_kg_m3=rho[1], R0_um=R0_um)
    )
    folder = sample_folder(out_dir, name, overwrite=overwrite)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    frames, centres = _render(
        contours, settings=s, camera=camera, offset_um=offset, jitter_px=jitter_px, rng=rng,
        allow_clipping=camera.allow_clipping,
    )  # fmt: skip
    log_start = None if log_interval_s is None else float(start_s)
    stem = recording_name(name, rpm) if log_start is None else f"{name}_run"
    path = write_recording(folder / stem, frames, fmt=fmt)
    videos = {path.name: rpm} if log_start is None else {}
    toml = experiment_toml(
        settings=s, rho_bead_kg_m3=rho[0], rho_fluid_kg_m3=rho[1], videos=videos, R0_um=R0_um
    )
    toml = toml.replace("[optics]\n", f"[optics]\nfps = {float(fps)!r}\n", 1)
    if log_start is not None:
        toml += _write_log(folder, name, path.name, rpm, log_start + times, log_interval_s, rng)
    atomic_write_text(folder / EXPERIMENT_NAME, toml)
    records = _records(contours, centres, times, G0s, alphas, betas, log_start)
    truth = {
        **_sample_truth(name, Gamma_N_m, R0_um, rho, law, rpm),
        "shape_source": chosen,
        "shape_detail": detail,
        "seed": int(seed),
        "format": fmt,
        "binning": int(camera.binning),
        "settings": s.to_dict(),
        "offset_um": offset,
        "jitter_px": float(jitter_px),
        "fps": float(fps),
        "recordings": [{"name": stem, "path": path.name, "rpm": float(rpm)}],
        "gel": {**gel.to_dict(duration), "duration_s": duration, "frames": records},
    }
    atomic_write_json(folder / TRUTH_NAME, truth)
    return SynthBead(bead_dir=folder, truth=truth, frames=pd.DataFrame.from_records(records))


def _check(rpm: float, fps: float, n_frames: int, fmt: str) -> None:
    if not (fps > 0 and int(n_frames) == n_frames and n_frames >= 2 and rpm > 0):
        raise SynthInputError("a gel needs one rpm > 0, fps > 0 and n_frames >= 2")
    if fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {fmt!r}")


def _sample_truth(name, Gamma_N_m, R0_um, rho, law, rpm) -> dict:
    """The bead's part of ``truth.json`` (a bead's keys; G0 null: it changes, ``gel.frames``)."""
    return {
        "synthetic": True,
        "generator": f"sdt_pipeline.synth.gel (sdt-pipeline {__version__})",
        "bead": name,
        "G0_Pa": None,
        "Gamma_N_m": float(Gamma_N_m),
        "Gamma_mN_m": 1e3 * float(Gamma_N_m),
        "R0_um": float(R0_um),
        "rho_bead_kg_m3": rho[0],
        "rho_fluid_kg_m3": rho[1],
        "delta_rho_kg_m3": rho[1] - rho[0],
        "law": law,
        "rpm": [float(rpm)],
        "omega_rad_s": float(omega_rad_s(rpm)),
    }


def _records(contours, centres, times, G0s, alphas, betas, log_start) -> list[dict]:
    """Each frame's truth: time (and log time in a run), G0, alpha, beta, d, centre."""
    records = []
    for k, (c, centre) in enumerate(zip(contours, centres, strict=True)):
        prof = contour_profile(c)
        records.append({
            "frame": k, "time_s": float(times[k]), "G0_Pa": float(G0s[k]),
            "log_time_s": None if log_start is None else float(log_start + times[k]),
            "alpha": alphas[k], "beta": betas[k],
            "aspect_ratio": prof.half_length_um / prof.r_max_um,
            "centre_row_px": float(centre[0]), "centre_col_px": float(centre[1]),
        })  # fmt: skip
    return records


def _write_log(folder: Path, name: str, video: str, rpm: float, times, interval_s, rng) -> str:
    """Write the log of a run at one speed; the video's ``[videos]`` line."""
    log_t, log_rpm, temps = log_samples(
        times, [(0.0, rpm)], interval_s, 1e-3, (25.0, 0.0, 0.01), rng
    )
    atomic_write_text(folder / f"{name}_log.csv", log_text(log_t, log_rpm, temps, "csv"))
    start = float(times[0])
    return f'"{video}" = {{rpm_log = "{name}_log.csv", start_s = {start!r}}}\n'


def truth_G0_of_window(truth: dict, first_frame: int, last_frame: int) -> float:
    """The mean true G0 (Pa) of the frames ``first_frame..last_frame`` of a gel's truth."""
    frames = [f for f in truth["gel"]["frames"] if first_frame <= f["frame"] <= last_frame]
    return math.fsum(f["G0_Pa"] for f in frames) / len(frames) if frames else math.nan
