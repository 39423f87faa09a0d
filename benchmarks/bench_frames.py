"""Frame analysis speed on one core: full per-frame analysis vs decoding alone, same file.

Renders a few 2600 x 1950 frames of a bead (d = 3) with :func:`sdt_pipeline.synth.render_frame`,
writes them as recordings in three formats (MJPG AVI, lossless FFV1 AVI, uncompressed multi-page
TIFF), and for each prints the decode-only rate, the rate of the full analysis (decoding
included: segmentation, edge fits, shape, walls, steady-state marking), their ratio (target
>= 0.5: the analysis costs no more than decoding), and the accuracy of the median aspect ratio
and R0 against the truth.

Usage: ``python benchmarks/bench_frames.py [N_FRAMES]`` (default 30 frames per recording).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import tifffile

from sdt_pipeline.config import Optics
from sdt_pipeline.measure import measure_recording
from sdt_pipeline.recordings import count_frames, read_frames
from sdt_pipeline.synth import RenderSettings, render_frame, spheroid_contour_rz, write_recording

N_DISTINCT = 4  # distinct renders (each takes ~2 s); the recording cycles through them
D_TRUE, R0_UM = 3.0, 730.0


def _one_core() -> None:
    """Pin the process (OpenCV, BLAS and all) to one core."""
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _write_all(folder: Path, frames: np.ndarray) -> dict[str, Path]:
    paths = {}
    h, w = frames.shape[1:]
    mjpg = folder / "mjpg.avi"
    writer = cv2.VideoWriter(str(mjpg), cv2.VideoWriter_fourcc(*"MJPG"), 10, (w, h), False)
    for f in frames:
        writer.write(f)
    writer.release()
    paths["MJPG AVI"] = mjpg
    paths["FFV1 AVI"] = write_recording(folder / "ffv1", frames, fmt="avi")
    tif = folder / "raw.tif"
    tifffile.imwrite(tif, frames)
    paths["TIFF (raw)"] = tif
    return paths


def main(argv: list[str]) -> int:
    n_frames = int(argv[0]) if argv else 30
    _one_core()
    settings = RenderSettings()
    b = R0_UM / D_TRUE ** (1 / 3)
    contour = spheroid_contour_rz(b, D_TRUE * b)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    distinct = [
        render_frame(contour, settings=settings, rng=rng, offset_um=4.0) for _ in range(N_DISTINCT)
    ]
    frames = np.stack([distinct[i % N_DISTINCT] for i in range(n_frames)])
    print(
        f"rendered {N_DISTINCT} frames {frames.shape[1]} x {frames.shape[2]} px in "
        f"{time.perf_counter() - t0:.1f} s; {n_frames} frames per recording; one core"
    )
    optics = Optics(settings.pixel_size_um, settings.refractive_index, "horizontal")
    # one-time set-up (the edge model's tables) is not a per-frame cost
    measure_recording(frames[:1], optics=optics, rpm=9000)
    with tempfile.TemporaryDirectory() as tmp:
        paths = _write_all(Path(tmp), frames)
        print("fps: frames per second, wall clock (CPU time of this process in brackets)")
        print(
            f"{'format':<12}{'decode fps':>18}{'analysis fps':>18}{'ratio':>13}"
            f"{'d err %':>10}{'R0 err %':>10}"
        )
        for label, path in paths.items():
            t, c = time.perf_counter(), time.process_time()
            n = count_frames(path)  # decoding alone
            dec = n / (time.perf_counter() - t), n / (time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            df = measure_recording(read_frames(path, native=True), optics=optics, rpm=9000)
            ana = len(df) / (time.perf_counter() - t), len(df) / (time.process_time() - c)
            d_err = (df["aspect_ratio"].median() / D_TRUE - 1) * 100
            r0_err = (df["R0_um"].median() / R0_UM - 1) * 100
            print(
                f"{label:<12}{dec[0]:>10.1f} ({dec[1]:>5.1f}){ana[0]:>10.1f} ({ana[1]:>5.1f})"
                f"{ana[0] / dec[0]:>7.2f} ({ana[1] / dec[1]:.2f}){d_err:>10.3f}{r0_err:>10.3f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
