"""Renderer accuracy and speed (``python benchmarks/bench_synth.py``; part of ``make bench``).

Accuracy: exact (noise-free, unblurred) renders of a spheroid against an independent
brute-force pixel average of the analytic projected thickness, and the total intensity against
``n`` times the volume. Speed: one frame at the paper's full size and 2 × 2-binned, one
recording, and the FE shapes of an 8-speed bead when DOLFINx is present.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sdt_pipeline.synth import (
    RenderSettings,
    bead_shapes,
    binned_settings,
    render_frame,
    render_recording,
    spheroid_contour_rz,
)

A_UM, C_UM = 450.0, 1500.0  # spheroid: equatorial radius, polar half-length
N = 1.299
# Sub-samples per pixel side of the brute-force reference (its own error ~ K^-1.5 at the edge).
K_REF = 400


def _reference_column(col, centre, px, rows):
    """Brute-force K_REF² midpoint average of 2 sqrt(r(z)² − (y_app/n)²) over pixels of a column
    (horizontal axis, no tilt)."""
    sub = (np.arange(K_REF) + 0.5) / K_REF - 0.5
    z = (col + sub - centre[1]) * px
    r2 = np.clip(A_UM**2 * (1.0 - (z / C_UM) ** 2), 0.0, None)
    out = np.empty(rows.size)
    for i, row in enumerate(rows):
        y_app = -(row + sub - centre[0]) * px
        out[i] = (2.0 * np.sqrt(np.clip(r2[None, :] - (y_app[:, None] / N) ** 2, 0.0, None))).mean()
    return out


def _timed(fn, repeat=3):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def accuracy() -> None:
    con = spheroid_contour_rz(A_UM, C_UM)
    volume = 4.0 / 3.0 * math.pi * A_UM**2 * C_UM
    print(f"spheroid a = {A_UM} um, c = {C_UM} um, n = {N}; reference {K_REF}^2 sub-samples/px")
    for px, shape in ((2.3, (1950, 2600)), (4.6, (975, 1300))):
        settings = RenderSettings(pixel_size_um=px, frame_shape=shape, refractive_index=N)
        centre = ((shape[0] - 1) / 2 + 0.37, (shape[1] - 1) / 2 + 0.21)
        for tilt in (0.0, 2.0):
            img = render_frame(
                con, settings=settings, exact=True, centre_px_rc=centre, tilt_deg=tilt
            )
            vol_err = img.sum() * px**2 / N / volume - 1.0
            print(
                f"  {px} um/px tilt {tilt:3.1f} deg: total intensity / (n V) - 1 = {vol_err:+.2e}"
            )
        img = render_frame(con, settings=settings, exact=True, centre_px_rc=centre)
        half = math.ceil(N * A_UM / px) + 2
        for label, col in (
            ("equator", round(centre[1])),
            ("near pole", round(centre[1] + 0.97 * C_UM / px)),
        ):
            rows = np.arange(round(centre[0]) - half, round(centre[0]) + half + 1)
            ref = _reference_column(col, centre, px, rows)
            err = np.abs(img[rows, col] - ref)
            print(
                f"  {px} um/px column at {label}: max |render - reference| = {err.max():.2e} um "
                f"({err.max() / (2 * A_UM):.1e} of the peak path 2a)"
            )


def speed() -> None:
    con = spheroid_contour_rz(A_UM, C_UM)
    rng = np.random.default_rng(0)
    full = RenderSettings()
    binned = binned_settings(full, 2)
    print("timings (best of 3):")
    for name, s in (("full 2600x1950 @ 2.3 um", full), ("binned 1300x975 @ 4.6 um", binned)):
        t_exact = _timed(lambda s=s: render_frame(con, settings=s, exact=True, tilt_deg=0.3))
        t_noisy = _timed(lambda s=s: render_frame(con, settings=s, rng=rng, tilt_deg=0.3))
        print(f"  render_frame {name}: exact {t_exact:.3f} s, noisy 8-bit {t_noisy:.3f} s")
    t_rec = _timed(
        lambda: render_recording(con, rng=rng, settings=binned, n_frames=6, n_transient=1), 1
    )
    print(f"  render_recording, 6 binned frames: {t_rec:.2f} s")
    import solver

    if solver.fem_available():
        rpm = [6000, 7500, 9000, 10000, 11000, 12000, 13500, 15000]
        for mesh in ("default", "fine"):
            t0 = time.perf_counter()
            bead_shapes(
                rpm, G0_Pa=6, Gamma_N_m=0.028, R0_um=800, rho_bead_kg_m3=997,
                rho_fluid_kg_m3=1900, source="fe", mesh=mesh,
            )  # fmt: skip
            print(f"  bead_shapes FE ({mesh} mesh, 8 speeds): {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    accuracy()
    speed()
