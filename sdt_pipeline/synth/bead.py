"""A synthetic bead's folder: one recording per rpm, ``experiment.toml`` and ``truth.json``.

:func:`synthesize` takes the settings grouped by what they describe (:mod:`~.spec`: the bead
and the fluid, the camera, each recording's frames over time, what is written) and runs the
steps in order: check the output and bin the camera, get the shapes, the load and the buoyancy
offsets, render and write each speed, then the text files. :func:`synthesize_bead` is the same
with every setting a keyword (the original interface).
"""

from __future__ import annotations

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
from sdt_pipeline.synth.geometry import (
    SynthInputError,
    contour_aspect_ratio,
    contour_profile,
    contour_volume_um3,
)
from sdt_pipeline.synth.recording import TRANSIENT_DECAY, render_recording
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import (
    BeadShapes,
    bead_shapes,
    buoyancy_offset_um,
    dimensionless_load,
    omega_rad_s,
)
from sdt_pipeline.synth.spec import (
    RecordingTiming,
    SynthBead,
    SynthCamera,
    SynthOutput,
    SynthSample,
)

__all__ = ["synthesize", "synthesize_bead"]


@dataclass(frozen=True)
class _Load:
    """The rest radius used, the one from the shapes' volume, and alpha (per rpm) and beta."""

    R0_um: float
    R0_from_volume_um: float
    alpha: NDArray | None
    beta: float | None


@dataclass(frozen=True)
class _Rendered:
    """The recordings written: ``[videos]`` entries, truth records and per-frame tables."""

    videos: dict[str, float]
    recordings: list[dict]
    tables: list[pd.DataFrame]


def synthesize_bead(
    out_dir: str | Path,
    *,
    rpm: ArrayLike | None = None,
    G0_Pa: float | None = None,
    Gamma_N_m: float | None = None,
    R0_um: float | None = None,
    rho_bead_kg_m3: float = 997.0,
    rho_fluid_kg_m3: float = 1900.0,
    shapes: BeadShapes | None = None,
    source: str = "auto",
    mesh: str | int = "default",
    name: str = "B1",
    settings: RenderSettings | None = None,
    binning: int = 1,
    n_frames: int = 6,
    n_transient: int = 2,
    fmt: str = "png",
    seed: int = 0,
    tilt_deg: float = 0.0,
    jitter_px: float = 0.3,
    transient_offset_um: float = 20.0,
    viscosity_Pa_s: float | None = None,
    law: str = "neo-hookean",
    law_params: Mapping[str, float] | None = None,
    write_R0: bool = True,
    R0_err_um: float | None = None,
    allow_clipping: bool = False,
    overwrite: bool = False,
) -> SynthBead:
    """Render one bead's recordings (one per rpm) with ``experiment.toml`` and ``truth.json``.

    :func:`synthesize` (which documents the shapes, the order of the speeds and the seeding)
    with the fields of its setting groups as keywords.

    Parameters
    ----------
    out_dir : str or Path
        The ``video_dir``; the bead's files go to ``out_dir/name/``.
    rpm, shapes, source, mesh, seed : optional
        As in :func:`synthesize`.
    G0_Pa, Gamma_N_m, R0_um, rho_bead_kg_m3, rho_fluid_kg_m3, viscosity_Pa_s : optional
        The bead and the fluid: the fields of :class:`SynthSample`.
    law, law_params : optional
        The bead's strain-energy law and its parameters (fields of :class:`SynthSample`).
    settings, binning, tilt_deg, allow_clipping : optional
        The camera: the fields of :class:`SynthCamera` (``settings`` default
        ``RenderSettings()``, the paper's set-up).
    n_frames, n_transient, jitter_px, transient_offset_um : optional
        The fields of :class:`RecordingTiming`.
    name, fmt, write_R0, R0_err_um, overwrite : optional
        The fields of :class:`SynthOutput`.

    Returns
    -------
    SynthBead
    """
    return synthesize(
        out_dir,
        rpm=rpm,
        shapes=shapes,
        source=source,
        mesh=mesh,
        seed=seed,
        sample=SynthSample(
            G0_Pa=G0_Pa,
            Gamma_N_m=Gamma_N_m,
            R0_um=R0_um,
            rho_bead_kg_m3=rho_bead_kg_m3,
            rho_fluid_kg_m3=rho_fluid_kg_m3,
            viscosity_Pa_s=viscosity_Pa_s,
            law=law,
            law_params=dict(law_params or {}),
        ),
        camera=SynthCamera(
            settings=settings if settings is not None else RenderSettings(),
            binning=binning,
            tilt_deg=tilt_deg,
            allow_clipping=allow_clipping,
        ),
        timing=RecordingTiming(
            n_frames=n_frames,
            n_transient=n_transient,
            jitter_px=jitter_px,
            transient_offset_um=transient_offset_um,
        ),
        output=SynthOutput(
            name=name, fmt=fmt, write_R0=write_R0, R0_err_um=R0_err_um, overwrite=overwrite
        ),
    )


def synthesize(
    out_dir: str | Path,
    *,
    rpm: ArrayLike | None = None,
    shapes: BeadShapes | None = None,
    source: str = "auto",
    mesh: str | int = "default",
    seed: int = 0,
    sample: SynthSample | None = None,
    camera: SynthCamera | None = None,
    timing: RecordingTiming | None = None,
    output: SynthOutput | None = None,
) -> SynthBead:
    """Render one bead's recordings (one per rpm) with ``experiment.toml`` and ``truth.json``.

    The shapes come from the forward model for ``sample`` and ``rpm`` (see :func:`bead_shapes`)
    or are given as ``shapes``. Speeds are rendered in increasing order, each recording's
    transient starting from the previous speed's shape (the first from rest). The steady offset
    is the inviscid (or viscous) buoyancy offset (:func:`buoyancy_offset_um`). Everything random
    derives from ``seed``: with ``children = numpy.random.SeedSequence(seed).spawn(n_rpm + 1)``,
    ``children[0]`` draws the bead's sub-pixel centre and ``children[k + 1]`` the ``k``-th
    speed's recording (in increasing rpm) through :func:`render_recording`, so each recording
    can be re-rendered alone from ``truth.json``.

    Parameters
    ----------
    out_dir : str or Path
        The ``video_dir``; the bead's files go to ``out_dir/output.name/``.
    rpm : array_like, optional
        Rotation speeds (required unless ``shapes`` is given).
    shapes : BeadShapes, optional
        Explicit shapes instead of the model's; ``R0_um`` is then taken from their volume
        unless ``sample`` gives it.
    source, mesh : optional
        Shape source and FE mesh for :func:`bead_shapes`.
    seed : int, optional
        Seed of ``numpy.random.SeedSequence``.
    sample : SynthSample, optional
        The bead and the fluid (default ``SynthSample()``: densities only).
    camera : SynthCamera, optional
        The camera, its binning and the axis tilt (default ``SynthCamera()``).
    timing : RecordingTiming, optional
        Frames per recording, transients, jitter (default ``RecordingTiming()``).
    output : SynthOutput, optional
        Bead name, format and what ``experiment.toml`` states (default ``SynthOutput()``).

    Returns
    -------
    SynthBead
    """
    sample = sample if sample is not None else SynthSample()
    camera = camera if camera is not None else SynthCamera()
    timing = timing if timing is not None else RecordingTiming()
    output = output if output is not None else SynthOutput()
    s = _binned_camera(camera, output)
    shapes = _resolve_shapes(rpm, shapes, source=source, mesh=mesh, sample=sample)
    load = _load(shapes, sample)
    offsets = buoyancy_offset_um(
        shapes.rpm,
        rho_bead_kg_m3=sample.rho_bead_kg_m3,
        rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
        R0_um=load.R0_um,
        viscosity_Pa_s=sample.viscosity_Pa_s,
    )
    bead_dir = _bead_dir(out_dir, output)
    seeds = np.random.SeedSequence(seed).spawn(len(shapes.rpm) + 1)
    centre = _bead_centre(s, np.random.default_rng(seeds[0]))
    rendered = _render_speeds(
        bead_dir,
        shapes,
        alpha=load.alpha,
        offsets_um=offsets,
        centre=centre,
        seeds=seeds[1:],
        settings=s,
        camera=camera,
        timing=timing,
        output=output,
    )
    truth = _truth(
        shapes,
        load,
        rendered,
        sample=sample,
        camera=camera,
        timing=timing,
        output=output,
        settings=s,
        centre=centre,
        seed=seed,
    )
    _write_texts(bead_dir, truth, rendered, load, sample=sample, output=output, settings=s)
    frames_df = pd.concat(rendered.tables, ignore_index=True)
    return SynthBead(bead_dir=bead_dir, truth=truth, frames=frames_df)


def _write_texts(
    bead_dir: Path,
    truth: dict,
    rendered: _Rendered,
    load: _Load,
    *,
    sample: SynthSample,
    output: SynthOutput,
    settings: RenderSettings,
) -> None:
    """Write the bead's ``experiment.toml`` (what the analysis is told) and ``truth.json``."""
    atomic_write_text(
        bead_dir / EXPERIMENT_NAME,
        experiment_toml(
            settings=settings,
            rho_bead_kg_m3=sample.rho_bead_kg_m3,
            rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
            videos=rendered.videos,
            R0_um=load.R0_um if output.write_R0 else None,
            R0_err_um=output.R0_err_um if output.write_R0 else None,
        ),
    )
    atomic_write_json(bead_dir / TRUTH_NAME, truth)


def _bead_centre(settings: RenderSettings, rng: np.random.Generator) -> NDArray:
    """The bead's mean centre: the frame's centre, moved by up to half a pixel each way."""
    rows, cols = settings.frame_shape
    return np.array([(rows - 1) / 2.0, (cols - 1) / 2.0]) + rng.uniform(-0.5, 0.5, 2)


def _binned_camera(camera: SynthCamera, output: SynthOutput) -> RenderSettings:
    """Check the bead name and the format; the camera's settings after binning."""
    name = output.name
    if not name or any(ch in name for ch in '/\\"') or name.startswith("."):
        raise SynthInputError(f"name: {name!r} is not a usable folder name")
    if output.fmt not in FORMATS:
        raise SynthInputError(f"format: expected one of {FORMATS}, got {output.fmt!r}")
    return recorded_settings(camera.settings, camera.binning, output.fmt)


def _resolve_shapes(
    rpm: ArrayLike | None,
    shapes: BeadShapes | None,
    *,
    source: str,
    mesh: str | int,
    sample: SynthSample,
) -> BeadShapes:
    """The explicit shapes (checked against ``rpm``) or the forward model's."""
    if shapes is not None:
        if rpm is not None and tuple(np.asarray(rpm, float).ravel()) != shapes.rpm:
            raise SynthInputError("synthesize_bead: rpm disagrees with shapes.rpm")
        return shapes
    if rpm is None or sample.G0_Pa is None or sample.Gamma_N_m is None or sample.R0_um is None:
        raise SynthInputError("synthesize_bead: give rpm, G0_Pa, Gamma_N_m and R0_um, or shapes")
    return bead_shapes(
        rpm,
        G0_Pa=sample.G0_Pa,
        Gamma_N_m=sample.Gamma_N_m,
        R0_um=sample.R0_um,
        rho_bead_kg_m3=sample.rho_bead_kg_m3,
        rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
        source=source,
        mesh=mesh,
        law=sample.law,
        law_params=sample.law_params,
    )


def _load(shapes: BeadShapes, sample: SynthSample) -> _Load:
    """R0 (given, else from the shapes' volume) and the dimensionless load of the truth."""
    volumes = np.array([contour_volume_um3(c) for c in shapes.contours_rz_um])
    r0_volume_um = float((3.0 * volumes.mean() / (4.0 * np.pi)) ** (1.0 / 3.0))
    r0 = float(sample.R0_um) if sample.R0_um is not None else r0_volume_um
    if sample.G0_Pa is not None and sample.Gamma_N_m is not None:
        alpha, beta = dimensionless_load(
            shapes.rpm,
            G0_Pa=sample.G0_Pa,
            Gamma_N_m=sample.Gamma_N_m,
            R0_um=r0,
            rho_bead_kg_m3=sample.rho_bead_kg_m3,
            rho_fluid_kg_m3=sample.rho_fluid_kg_m3,
        )
    else:
        alpha = np.array(shapes.alpha) if shapes.alpha is not None else None
        beta = shapes.beta
    return _Load(R0_um=r0, R0_from_volume_um=r0_volume_um, alpha=alpha, beta=beta)


def _bead_dir(out_dir: str | Path, output: SynthOutput) -> Path:
    """The bead's folder, created; refused when it holds files and ``overwrite`` is off."""
    return sample_folder(out_dir, output.name, overwrite=output.overwrite)


def _render_speeds(
    bead_dir: Path,
    shapes: BeadShapes,
    *,
    alpha: NDArray | None,
    offsets_um: NDArray,
    centre: NDArray,
    seeds: list[np.random.SeedSequence],
    settings: RenderSettings,
    camera: SynthCamera,
    timing: RecordingTiming,
    output: SynthOutput,
) -> _Rendered:
    """Render and write each speed's recording in increasing rpm (``seeds[k]``: speed ``k``)."""
    s = settings
    previous_d = 1.0
    rendered = _Rendered(videos={}, recordings=[], tables=[])
    for k in np.argsort(shapes.rpm, kind="stable"):
        rpm_k = shapes.rpm[k]
        contour = shapes.contours_rz_um[k]
        frames, table = render_recording(
            contour,
            rng=np.random.default_rng(seeds[k]),
            settings=s,
            n_frames=timing.n_frames,
            n_transient=timing.n_transient,
            start_aspect_ratio=previous_d,
            centre_px_rc=tuple(centre),
            tilt_deg=camera.tilt_deg,
            offset_um=float(offsets_um[k]),
            transient_offset_um=timing.transient_offset_um,
            jitter_px=timing.jitter_px,
            allow_clipping=camera.allow_clipping,
        )
        stem = recording_name(output.name, rpm_k)
        path = write_recording(bead_dir / stem, frames, fmt=output.fmt)
        rendered.videos[path.name] = rpm_k
        prof = contour_profile(contour)
        rendered.recordings.append(
            {
                "name": stem,
                "path": path.name,
                "rpm": rpm_k,
                "omega_rad_s": float(omega_rad_s(rpm_k)),
                "alpha": None if alpha is None else float(alpha[k]),
                "aspect_ratio": prof.half_length_um / prof.r_max_um,
                "d_max_um": 2.0 * prof.half_length_um,
                "d_min_um": 2.0 * prof.r_max_um,
                "volume_um3": prof.volume_um3,
                "offset_um": float(offsets_um[k]),
                "offset_apparent_um": s.refractive_index * float(offsets_um[k]),
                "n_frames": int(timing.n_frames),
                "n_transient": int(timing.n_transient),
                "frames": table.to_dict(orient="records"),
                "contour_rz_um": np.asarray(contour).tolist(),
            }
        )
        rendered.tables.append(table.assign(recording=stem, rpm=rpm_k))
        previous_d = contour_aspect_ratio(contour)
    return rendered


def _truth(
    shapes: BeadShapes,
    load: _Load,
    rendered: _Rendered,
    *,
    sample: SynthSample,
    camera: SynthCamera,
    timing: RecordingTiming,
    output: SynthOutput,
    settings: RenderSettings,
    centre: NDArray,
    seed: int,
) -> dict:
    """The content of ``truth.json`` (schema: ``sample_frames/README.md``)."""
    order = np.argsort(shapes.rpm, kind="stable")
    alpha, beta = load.alpha, load.beta
    Gamma_N_m = sample.Gamma_N_m
    rho_bead, rho_fluid = sample.rho_bead_kg_m3, sample.rho_fluid_kg_m3
    return {
        "synthetic": True,
        "generator": f"sdt_pipeline.synth (sdt-pipeline {__version__})",
        "bead": output.name,
        "G0_Pa": sample.G0_Pa,
        "Gamma_N_m": Gamma_N_m,
        "Gamma_mN_m": None if Gamma_N_m is None else 1e3 * Gamma_N_m,
        "R0_um": load.R0_um,
        "R0_from_volume_um": load.R0_from_volume_um,
        "rho_bead_kg_m3": float(rho_bead),
        "rho_fluid_kg_m3": float(rho_fluid),
        "delta_rho_kg_m3": float(rho_fluid - rho_bead),
        "beta": None if beta is None else float(beta),
        "law": shapes.detail.get("law", sample.law if shapes.source != "explicit" else None),
        "law_params": shapes.detail.get("law_params", dict(sample.law_params)),
        "rpm": [float(r) for r in sorted(shapes.rpm)],
        "aspect_ratio": [float(shapes.aspect_ratio[i]) for i in order],
        "alpha": None if alpha is None else [float(alpha[i]) for i in order],
        "shape_source": shapes.source,
        "shape_detail": shapes.detail,
        "seed": int(seed),
        "format": output.fmt,
        "binning": int(camera.binning),
        "settings": settings.to_dict(),
        "settings_before_binning": camera.settings.to_dict(),
        "tilt_deg": float(camera.tilt_deg),
        "centre_px_rc": centre.tolist(),
        "jitter_px": float(timing.jitter_px),
        "transient_offset_um": float(timing.transient_offset_um),
        "transient_decay": TRANSIENT_DECAY,
        "viscosity_Pa_s": sample.viscosity_Pa_s,
        "R0_written": bool(output.write_R0),
        "R0_err_um": output.R0_err_um if output.write_R0 else None,
        "recordings": rendered.recordings,
    }
