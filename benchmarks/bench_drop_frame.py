"""Per-frame drop measurement on one core: edge detection, the Young–Laplace fit, end to end.

Renders 2600 x 1950 frames of a liquid drop (the paper's camera, L/D ~ 3, a ~ 500 µm) in both
imaging modes (:func:`sdt_pipeline.synth.render_drop_frame`), then prints per frame (best of
several runs, ms of CPU time): the polarity check, the edge detection (segmentation and the
sub-pixel edge fit; backlit, the rim fit of :mod:`~sdt_pipeline.image.backlit_rim` within it,
also on a frame of the sample's backlit drop D1), the model-free shape, the rotating
Young–Laplace fit alone (target <= 20 ms) and
:func:`~sdt_pipeline.drop.frame.measure_drop_frame` end to end; and, on recordings of
those frames (lossless FFV1 AVI, uncompressed TIFF), the decode-only rate against decode +
measurement (frames per second, wall clock and CPU time), with the recovered Γ and L/D against
the truth.

Usage: ``python benchmarks/bench_drop_frame.py [N_FRAMES]`` (default 12 frames per recording).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import tifffile

from sdt_pipeline.config import Optics
from sdt_pipeline.drop.frame import measure_drop_frame
from sdt_pipeline.drop.young_laplace import fit_young_laplace, lam_for_aspect_ratio
from sdt_pipeline.image import bead_shape, brightfield, fit_edges, segment_bead
from sdt_pipeline.image.brightfield import fit_step_edges, segment_silhouette
from sdt_pipeline.image.polarity import detect_polarity
from sdt_pipeline.physics import omega_from_rpm
from sdt_pipeline.recordings import read_frames
from sdt_pipeline.synth import (
    RenderSettings,
    drop_contour_rz_um,
    render_drop_frame,
    write_recording,
)
from solver.drop_family import pt_from_lam

GAMMA_N_M, RADIUS_UM, DELTA_RHO, RPM = 7.0e-4, 500.0, 200.0, 6000.0
N_DISTINCT = 3  # distinct renders per mode; the recording cycles through them


def _one_core() -> None:
    """Pin the process (OpenCV, BLAS and all) to one core."""
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def best_ms(fn: Callable[[], object], *, repeat: int = 5) -> float:
    """Best CPU time of this process for one call of ``fn`` (ms): on a shared machine the wall
    clock also counts the other processes' turns on the core."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return 1e3 * best


def _rim_fit_ms(frame: np.ndarray) -> float:
    """CPU time (ms) of the backlit rim fit alone on one frame (its inputs caught in one edge
    fit)."""
    caught, real = {}, brightfield.fit_rim_profiles

    def keep(*args):
        caught["args"] = args
        return real(*args)

    brightfield.fit_rim_profiles = keep
    try:
        seg = segment_silhouette(frame, axis_horizontal=True).segmentation
        fit_step_edges(frame, seg, saturation=255.0)
    finally:
        brightfield.fit_rim_profiles = real
    return best_ms(lambda: real(*caught["args"])) if caught else float("nan")


def _sample_d1() -> None:
    """End to end and rim-fit cost per frame on the sample's backlit drop D1 (975 x 500 px)."""
    folder = Path(__file__).resolve().parents[1] / "sample_frames" / "D1" / "D1_7000rpm"
    if not folder.is_dir():
        return
    frame = cv2.imread(str(sorted(folder.glob("*.png"))[0]), cv2.IMREAD_UNCHANGED)
    optics = Optics(4.6, 1.333, "horizontal", imaging="brightfield", camera_gamma=1.0)
    kwargs = {"optics": optics, "imaging": "brightfield",
              "omega_rad_s": float(omega_from_rpm(7000.0)), "delta_rho_kg_m3": 268.0}  # fmt: skip
    measure_drop_frame(frame, **kwargs)
    print(f"\n## sample D1 frame ({frame.shape[0]} x {frame.shape[1]} px, backlit)")
    print(f"{'rim fit':<20}{_rim_fit_ms(frame):8.1f} ms per frame")
    end_to_end = best_ms(lambda: measure_drop_frame(frame, **kwargs))
    print(f"{'end to end':<20}{end_to_end:8.1f} ms per frame (measure_drop_frame)")


def _stages(frame: np.ndarray, optics: Optics, imaging: str) -> dict[str, float]:
    """Per-stage times (ms) of one frame."""
    if imaging == "brightfield":
        segment = lambda: segment_silhouette(frame, axis_horizontal=True).segmentation  # noqa: E731
        edges_of = lambda seg: fit_step_edges(frame, seg, saturation=255.0)  # noqa: E731
    else:
        segment = lambda: segment_bead(frame, axis_horizontal=True)  # noqa: E731
        edges_of = lambda seg: fit_edges(frame, seg, saturation=255.0)  # noqa: E731
    seg = segment()
    edges = edges_of(seg)
    shape = bead_shape(edges, refractive_index=optics.refractive_index, axis_angle_rad=0.0)
    lam = lam_for_aspect_ratio(shape.length_px / shape.width_true_px)
    start = {
        "refractive_index": optics.refractive_index,
        "centre_rc": shape.centroid_rc,
        "axis_angle_rad": shape.axis_angle_rad,
        "apex_radius_px": 0.5 * shape.width_true_px / (1.0 + float(pt_from_lam(lam)[0])),
        "lam": lam,
    }
    times = {
        "polarity": best_ms(lambda: detect_polarity(frame)),
        "segmentation": best_ms(segment),
        "edge fit": best_ms(lambda: edges_of(seg)),
        "shape": best_ms(
            lambda: bead_shape(edges, refractive_index=optics.refractive_index, axis_angle_rad=0.0)
        ),
        "Young-Laplace fit": best_ms(lambda: fit_young_laplace(edges.boundary_px_rc, **start)),
    }
    if imaging == "brightfield":
        times[" of it the rim fit"] = _rim_fit_ms(frame)
    return times


def main(argv: list[str]) -> int:
    n_frames = int(argv[0]) if argv else 12
    _one_core()
    settings = RenderSettings()
    optics = Optics(settings.pixel_size_um, settings.refractive_index, "horizontal")
    omega = float(omega_from_rpm(RPM))
    contour, shape, apex_um = drop_contour_rz_um(
        Gamma_N_m=GAMMA_N_M, delta_rho_kg_m3=DELTA_RHO, radius_um=RADIUS_UM, omega_rad_s=omega
    )
    print(
        f"drop: Gamma {1e3 * GAMMA_N_M:g} mN/m, a = {RADIUS_UM:g} um, L/D = "
        f"{shape.aspect_ratio:.3f}, L = {shape.length * apex_um:.0f} um; frames "
        f"{settings.frame_shape[0]} x {settings.frame_shape[1]} px; one core"
    )
    _sample_d1()
    rng = np.random.default_rng(0)
    for imaging in ("fluorescence", "brightfield"):
        _bench_mode(imaging, contour, settings, optics, omega, shape.aspect_ratio, n_frames, rng)
    return 0


def _rates(label: str, path: Path, kwargs: dict) -> list[dict]:
    """Print the decode-only and decode + measurement rates of one recording; its rows."""
    t0, c0 = time.perf_counter(), time.process_time()
    n = sum(1 for _ in read_frames(path, native=True))
    decode = n / (time.perf_counter() - t0), n / (time.process_time() - c0)
    t0, c0 = time.perf_counter(), time.process_time()
    rows = [measure_drop_frame(f, **kwargs) for f in read_frames(path, native=True)]
    full = len(rows) / (time.perf_counter() - t0), len(rows) / (time.process_time() - c0)
    print(
        f"{label:<11} {n} frames: decode only {decode[0]:6.1f} fps ({decode[1]:.1f} CPU), "
        f"decode + measurement {full[0]:6.1f} fps ({full[1]:.1f} CPU); ratio "
        f"{full[0] / decode[0]:.2f} ({full[1] / decode[1]:.2f} CPU)"
    )
    return rows


def _bench_mode(
    imaging: str,
    contour: np.ndarray,
    settings: RenderSettings,
    optics: Optics,
    omega: float,
    aspect_ratio: float,
    n_frames: int,
    rng: np.random.Generator,
) -> None:
    """Stage timings, end-to-end and decode rates, and accuracy in one imaging mode."""
    t0 = time.perf_counter()
    distinct = [
        render_drop_frame(contour, imaging=imaging, settings=settings, rng=rng, offset_um=3.0)
        for _ in range(N_DISTINCT)
    ]
    print(f"\n## {imaging} (rendered {N_DISTINCT} frames in {time.perf_counter() - t0:.1f} s)")
    kwargs = {"optics": optics, "imaging": imaging, "omega_rad_s": omega,
              "delta_rho_kg_m3": DELTA_RHO}  # fmt: skip
    first = distinct[0]
    measure_drop_frame(first, **kwargs)  # one-time set-up (tables) is not a per-frame cost
    for stage, ms in _stages(first, optics, imaging).items():
        print(f"{stage:<20}{ms:8.1f} ms per frame")
    end_to_end = best_ms(lambda: measure_drop_frame(first, **kwargs))
    print(f"{'end to end':<20}{end_to_end:8.1f} ms per frame (measure_drop_frame)")
    frames = np.stack([distinct[i % N_DISTINCT] for i in range(n_frames)])
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"FFV1 AVI": write_recording(Path(tmp) / "rec", frames, fmt="avi")}
        paths["TIFF (raw)"] = Path(tmp) / "raw.tif"
        tifffile.imwrite(paths["TIFF (raw)"], frames)
        for label, path in paths.items():
            rows = _rates(label, path, kwargs)
    gamma = np.array([r["Gamma_mN_m"] for r in rows])
    ld = np.array([r["aspect_ratio"] for r in rows])
    print(
        f"median Gamma {np.median(gamma) / (1e3 * GAMMA_N_M) - 1:+.2e} relative to the truth "
        f"(frame scatter {np.std(gamma) / np.median(gamma):.1e}); median L/D "
        f"{np.median(ld) / aspect_ratio - 1:+.2e}; method {rows[0]['method']}"
    )


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
