"""Liquid-drop forward model: time per profile, per inverse, per vectorised lookup; accuracy.

Run: ``.venv/bin/python benchmarks/bench_drop.py``. Prints plain-text figures (one core; best
of several repeats); nothing is asserted.
"""

from __future__ import annotations

import time

import numpy as np

from solver import drop
from solver.drop_family import drop_table
from solver.drop_model import DropModel


def best_time(fn, *, repeat: int = 5, number: int = 1) -> float:
    """Best wall time of ``number`` calls of ``fn``, per call (s)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def section(title: str) -> None:
    print(f"\n## {title}", flush=True)


def timings() -> None:
    section("Timings (one core)")
    drop_table.cache_clear()
    t0 = time.perf_counter()
    drop_table()
    print(f"lookup table build (once per process): {1e3 * (time.perf_counter() - t0):.1f} ms")
    for label, kwargs in [
        ("alpha = 0.1 (L/D 1.26), ode", {"alpha": 0.1, "method": "ode"}),
        ("alpha = 0.148 (L/D 2.5), ode", {"alpha": 0.148, "method": "ode"}),
        ("alpha = 0.148, first-integral", {"alpha": 0.148, "method": "first-integral"}),
        ("gap = 1e-30 (L/D 19.9), first-integral", {"alpha_gap": 1e-30}),
    ]:
        t = best_time(lambda kw=kwargs: drop.drop_profile(**kw))
        print(f"drop_profile {label:42s} {1e3 * t:7.2f} ms (129 contour rows)")
    for x in (1.5, 4.0, 20.0):
        t = best_time(lambda x=x: drop.alpha_for_aspect_ratio(x))
        t_shape = best_time(lambda x=x: drop.drop_for_aspect_ratio(x))
        print(
            f"inverse L/D = {x:4g}: alpha_for_aspect_ratio {1e3 * t:6.2f} ms, "
            f"drop_for_aspect_ratio (with contour) {1e3 * t_shape:6.2f} ms"
        )
    xs = np.linspace(1.05, 30.0, 10_000)
    for name, fn in [
        ("vonnegut_factor", drop.vonnegut_factor),
        ("volume_over_r3", drop.volume_over_r3),
    ]:
        t = best_time(lambda fn=fn: fn(xs), repeat=5, number=3)
        print(f"{name}(10_000 values): {1e3 * t:.2f} ms ({1e9 * t / xs.size:.0f} ns per value)")
    model = DropModel(Gamma_N_m=5e-3, delta_rho_kg_m3=200.0, radius_m=0.5e-3)
    omegas = np.linspace(100.0, 1500.0, 20)
    t = best_time(lambda: model.predict(omegas), repeat=5, number=20)
    print(f"DropModel.predict(20 omegas): {1e6 * t:.0f} us")
    t = best_time(lambda: model.contour_rz_m(800.0))
    print(f"DropModel.contour_rz_m (one omega, exact): {1e3 * t:.2f} ms")


def accuracy() -> None:
    section("Accuracy")
    worst = 0.0
    for alpha in (0.01, 0.05, 0.1, 0.14, 0.148):
        ode = drop.drop_profile(alpha, method="ode")
        fi = drop.drop_profile(alpha, method="first-integral")
        rel = max(abs(ode.aspect_ratio / fi.aspect_ratio - 1), abs(ode.volume / fi.volume - 1))
        worst = max(worst, rel)
    print(f"ode vs first-integral, alpha in [0.01, 0.148]: max rel diff (L/D, V) {worst:.1e}")
    for gap in (1e-6, 1e-8, 1e-10):
        ode = drop.drop_profile(alpha_gap=gap, method="ode")
        fi = drop.drop_profile(alpha_gap=gap, method="first-integral")
        print(
            f"  gap {gap:.0e} (L/D {fi.aspect_ratio:5.2f}): ode rel error in L/D "
            f"{abs(ode.aspect_ratio / fi.aspect_ratio - 1):.1e}"
        )
    rng = np.random.default_rng(0)
    xs = np.concatenate([1 + 10 ** rng.uniform(-6, 0, 100), rng.uniform(2.0, 100.0, 100)])
    ef = ev = 0.0
    for x in xs:
        s = drop.drop_for_aspect_ratio(x, n_points=2, method="first-integral")
        ef = max(ef, abs(float(drop.vonnegut_factor(x)) / s.vonnegut_factor - 1))
        ev = max(ev, abs(float(drop.volume_over_r3(x)) / s.volume_over_r3 - 1))
    print(f"tables vs direct solves, 200 random L/D in [1 + 1e-6, 100]: f {ef:.1e}, V/r^3 {ev:.1e}")
    print(f"{'L/D':>6} {'f - 1':>10} {'V/r^3':>10}")
    for x in (1.1, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0):
        f, v = float(drop.vonnegut_factor(x)), float(drop.volume_over_r3(x))
        print(f"{x:6g} {f - 1:10.3e} {v:10.4f}")


if __name__ == "__main__":
    timings()
    accuracy()
