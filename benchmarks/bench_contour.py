"""Cost of the contour fit (issue 27) per frame. Prints its figures.

- ``fit_outlines`` of one speed on F frames of 160 edge points (the edge fit's profile count),
  F = 4, 10, 20: seconds per fit and per frame (target: below the frame stage's own cost per
  frame, ~0.5-1 s for a full 2600 x 1950 frame, so the contour fit is not the bottleneck);
- the same with no law stated (every law fitted on the outline, as sdt-analyze does);
- the edge points of one full frame found again (``frame_edges``: the contour method's extra
  read of each steady frame), on a render of the paper's camera.

Timings on a shared machine are noisy; the figures are medians of a few runs.

Usage: ``.venv/bin/python benchmarks/bench_contour.py``
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.interpolate import CubicSpline

import solver
from sdt_pipeline.config import Optics
from sdt_pipeline.fit.contour import SpeedOutlines, fit_outlines
from sdt_pipeline.fit.contour_laws import choose_law
from sdt_pipeline.fit.contour_method import LAW_WEIGH_FRAMES
from sdt_pipeline.measure import frame_edges
from sdt_pipeline.pipeline.contour import MAX_FRAMES_PER_SPEED
from sdt_pipeline.synth import RenderSettings, bead_shapes, render_frame

PX_UM, N, R0_UM, DRHO = 2.3, 1.299, 800.0, 903.0
OMEGA, G0, BETA = 1256.6, 8.3, 4.5


def outline(table, rng, alpha, centre):
    """160 noisy points on the table's outline at (alpha, BETA), (row, col) px."""
    c = table.contour(alpha, BETA)
    t = np.linspace(0, 1, len(c))
    dense = np.linspace(0, 1, 20 * len(c))
    r, z = CubicSpline(t, c[:, 0])(dense), CubicSpline(t, c[:, 1])(dense)
    across, along = r * R0_UM * N / PX_UM, z * R0_UM / PX_UM
    phi = np.linspace(0, 2 * np.pi, 160, endpoint=False)
    f = np.abs(np.arctan2(np.abs(np.sin(phi)), np.cos(phi)))
    f = np.where(f > np.pi / 2, np.pi - f, f)
    rho = np.interp(f, np.arctan2(across, along), np.hypot(across, along))
    rho += rng.normal(0, 0.15, phi.size)
    return np.column_stack([centre[0] - rho * np.sin(phi), centre[1] + rho * np.cos(phi)])


def bench_fit(table, frames: int, *, laws: bool = False) -> float:
    rng = np.random.default_rng(frames)
    alpha = DRHO * (R0_UM * 1e-6) ** 2 * OMEGA**2 / G0
    centres = [(500 + rng.normal(0, 2), 900 + rng.normal(0, 2)) for _ in range(frames)]
    speed = SpeedOutlines(
        "bench",
        OMEGA,
        tuple(outline(table, rng, alpha, c) for c in centres),
        np.array([(c[0] + 0.5, c[1] - 0.5, 0.0) for c in centres]),
        float(table.aspect_ratio(alpha, BETA)),
    )
    kwargs = dict(pixel_size_um=PX_UM, refractive_index=N, R0_m=790e-6, delta_rho_kg_m3=DRHO)
    times = []
    for _ in range(1 if laws else 3):
        start = time.perf_counter()
        if laws:  # no law stated: every law fitted on the outline (choose_law)
            choose_law((speed,), {}, kwargs)
        else:
            fit_outlines((speed,), source=table, **kwargs)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_edges() -> float:
    settings = RenderSettings()
    shapes = bead_shapes(
        [12000],
        G0_Pa=G0,
        Gamma_N_m=BETA * G0 * R0_UM * 1e-6,
        R0_um=R0_UM,
        rho_bead_kg_m3=997,
        rho_fluid_kg_m3=1900,
        source="table",
    )
    image = render_frame(shapes.contours_rz_um[0], settings=settings, rng=np.random.default_rng(0))
    optics = Optics(settings.pixel_size_um, settings.refractive_index, "horizontal")
    times = []
    for _ in range(3):
        start = time.perf_counter()
        frame_edges(image, optics=optics)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    table = solver.load_table()
    table.contour(1.0, 1.0)  # build the interpolant outside the timing
    for frames in (4, 10, 20):
        t = bench_fit(table, frames)
        print(
            f"contour fit, one speed, {frames:2d} frames x 160 points: {t:6.2f} s"
            f" ({1e3 * t / frames:5.0f} ms per frame)"
        )
    t = bench_fit(table, LAW_WEIGH_FRAMES, laws=True)
    print(
        f"the laws weighed on {LAW_WEIGH_FRAMES} frames (no law stated, once per bead):"
        f" {t:6.2f} s ({1e3 * t / MAX_FRAMES_PER_SPEED:5.0f} ms per frame of a"
        f" {MAX_FRAMES_PER_SPEED}-frame speed)"
    )
    print(f"edge points of one 2600 x 1950 frame found again: {bench_edges():.2f} s")


if __name__ == "__main__":
    main()
