"""Cost of the contour fit (issue 27) per frame. Prints its figures.

- ``fit_outlines`` of one speed on F frames of 160 edge points (the edge fit's profile count),
  F = 4, 10, 20: seconds per fit and per frame (the edge offsets chosen as sdt-analyze does:
  fitted held and free);
- the laws weighed with no law stated (every law fitted on the outline, as sdt-analyze does
  once per bead on 6 frames), the law tables' one-time load apart;
- a one-speed recording of 100 frames: every contour fit sdt-analyze makes for it (the fit of
  20 frames, the laws weighed on 6, G0(t) in 12 windows of 8 frames), to compare with the
  frame stage's own cost for 100 frames (~1.5 s CPU);
- the edge points of one full frame found again (``frame_edges``: the contour method's extra
  read of each frame it fits), on a render of the paper's camera.

CPU seconds (``time.process_time``; the machine is shared, wall times are noisier). Measured
here at load 5-9 on 2 cores (noisy), main 1e12560 (the same script with PYTHONPATH at main's
checkout) -> this fit (fit/contour_problem.py; the same optimum and errors):

=================================================  ============  ============
figure (CPU)                                        main          now
=================================================  ============  ============
fit of one speed, 20 frames x 160 points            0.91 s        0.13-0.18 s
per frame (20 frames)                               45 ms         7-9 ms
the laws weighed, 6 frames (tables loaded)          3.9 s         1.0-1.2 s
100-frame recording, all its contour fits           7.4 s         1.5-1.8 s
=================================================  ============  ============

At load 0.4 main's wall times were 1.5 s (20 frames, 74 ms per frame) and 11.5 s (the laws
with the tables' load): its dense Jacobian's BLAS calls cost more wall than CPU on a loaded
machine.

Usage: ``.venv/bin/python benchmarks/bench_contour.py``
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.interpolate import CubicSpline

import solver
from sdt_pipeline.config import Optics
from sdt_pipeline.fit import law_options
from sdt_pipeline.fit.contour import SpeedOutlines, fit_outlines
from sdt_pipeline.fit.contour_laws import choose_law
from sdt_pipeline.fit.contour_method import LAW_WEIGH_FRAMES, _fewer_frames
from sdt_pipeline.fit.contour_windows import fit_windows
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


KWARGS = dict(pixel_size_um=PX_UM, refractive_index=N, R0_m=790e-6, delta_rho_kg_m3=DRHO)


def speed_of(table, frames: int) -> SpeedOutlines:
    """One speed of ``frames`` noisy outlines, each about its own centre."""
    rng = np.random.default_rng(frames)
    alpha = DRHO * (R0_UM * 1e-6) ** 2 * OMEGA**2 / G0
    centres = [(500 + rng.normal(0, 2), 900 + rng.normal(0, 2)) for _ in range(frames)]
    return SpeedOutlines(
        "bench",
        OMEGA,
        tuple(outline(table, rng, alpha, c) for c in centres),
        np.array([(c[0] + 0.5, c[1] - 0.5, 0.0) for c in centres]),
        float(table.aspect_ratio(alpha, BETA)),
    )


def cpu(work, repeat: int = 3) -> float:
    """The median CPU seconds of ``work()``."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        work()
        times.append(time.process_time() - start)
    return statistics.median(times)


def bench_fit(table, frames: int) -> float:
    speed = speed_of(table, frames)
    return cpu(lambda: fit_outlines((speed,), source=table, **KWARGS))


def bench_laws(table) -> float:
    """No law stated: every law fitted on the outline (choose_law, as sdt-analyze does)."""
    speeds = _fewer_frames((speed_of(table, MAX_FRAMES_PER_SPEED),))
    return cpu(lambda: choose_law(speeds, {}, KWARGS), repeat=1)


def bench_recording(table, frames: int = 100) -> float:
    """Every contour fit of a one-speed recording of ``frames`` frames."""
    speed = speed_of(table, frames)
    pick = np.unique(np.linspace(0, frames - 1, MAX_FRAMES_PER_SPEED).round().astype(int))
    fitted = SpeedOutlines(
        "bench",
        OMEGA,
        tuple(speed.points_px_rc[i] for i in pick),
        speed.poses[pick],
        speed.aspect_ratio,
    )

    def work():
        fit = fit_outlines((fitted,), source=table, **KWARGS)
        offsets = fit.edge_offsets_fitted  # as sdt-analyze: the bead's choice for all
        choose_law(_fewer_frames((fitted,)), {}, KWARGS, offsets)
        fit_windows(speed, list(range(frames)), source=table, edge_offsets=offsets, **KWARGS)

    return cpu(work, repeat=1)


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
    return cpu(lambda: frame_edges(image, optics=optics))


def main() -> None:
    table = solver.load_table()
    table.contour(1.0, 1.0)  # build the interpolant outside the timing
    start = time.process_time()
    for law in ("mooney-rivlin", "gent"):
        law_options.law_table(law)
    print(f"law tables loaded (once per process): {time.process_time() - start:.2f} s CPU")
    for frames in (4, 10, 20):
        t = bench_fit(table, frames)
        print(
            f"contour fit, one speed, {frames:2d} frames x 160 points: {t:6.2f} s CPU"
            f" ({1e3 * t / frames:5.1f} ms per frame)"
        )
    t = bench_laws(table)
    print(
        f"the laws weighed on {LAW_WEIGH_FRAMES} frames (no law stated, once per bead):"
        f" {t:6.2f} s CPU ({1e3 * t / MAX_FRAMES_PER_SPEED:5.0f} ms per frame of a"
        f" {MAX_FRAMES_PER_SPEED}-frame speed)"
    )
    t = bench_recording(table)
    print(
        "a one-speed recording of 100 frames, all its contour fits (20-frame fit, laws,"
        f" 12 windows of 8): {t:6.2f} s CPU ({1e3 * t / 100:5.1f} ms per frame)"
    )
    print(f"edge points of one 2600 x 1950 frame found again: {bench_edges():.2f} s CPU")


if __name__ == "__main__":
    main()
