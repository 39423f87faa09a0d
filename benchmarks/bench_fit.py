"""Fit timings and 1-sigma coverage of the fit. Prints its figures.

- time of ``fit_series`` on the model table for 10 points (target <= 0.2 s), forward and paper;
- time of the forward fit with the final direct DOLFINx check (coarse and default mesh);
- coverage of the standard errors and profile intervals over many noise seeds;
- laws: a fit with a free law parameter (Gent Jm, on its table; target <= 1 s) and
  with ``law="auto"``, and the coverage of the errors of Jm, G0 and Gamma over seeds on a Gent
  bead (Jm = 15) rendered from its table with noise.

Usage: ``.venv/bin/python benchmarks/bench_fit.py [N_SEEDS]`` (default 400; the law coverage
uses N_SEEDS / 4).
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

import solver
from sdt_pipeline.fit import fit_series, omega_from_rpm

R0_M = 0.8e-3
DRHO = 1900.0 - 997.0
G0_PA = 10.0
GAMMA_N_M = 0.030
RPM = np.linspace(6000.0, 15000.0, 10)
SIGMA_D = 0.02


def truth_series(table, G0=G0_PA, Gamma=GAMMA_N_M, R0=R0_M, rpm=RPM):
    omega = omega_from_rpm(rpm)
    alpha = DRHO * R0**2 * omega**2 / G0
    return omega, table.aspect_ratio(alpha, Gamma / (G0 * R0))


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times)


def laws(n_seeds: int) -> None:
    """Timings of a free-law fit and of auto; coverage of the law fit's errors."""
    gent = solver.load_law_table("gent").at({"Jm": 15.0})
    omega, d = truth_series(gent)
    sig = np.full(d.size, SIGMA_D / 4)
    kw = dict(R0_m=R0_M, delta_rho_kg_m3=DRHO, fe_check=False)
    rng = np.random.default_rng(7)
    noisy = d + rng.normal(0.0, SIGMA_D / 4, d.size)
    for law in ("gent", "auto"):
        fit_series(omega, noisy, sig, law=law, **kw)  # warm the tables' caches
        cpu = time.process_time()
        med, best = timed(lambda law=law: fit_series(omega, noisy, sig, law=law, **kw), 5)
        cpu = (time.process_time() - cpu) / 5
        r = fit_series(omega, noisy, sig, law=law, **kw)
        print(
            f"law={law}: median {med:.2f} s, best {best:.2f} s, CPU {cpu:.2f} s per fit"
            + (" (target <= 1 s)" if law == "gent" else "")
            + f"; chosen {r.law}, Jm ="
            f" {r.law_params.get('Jm', float('nan')):.3g} ± {r.law_params_err.get('Jm', 0):.2g}"
        )
    hits = np.zeros(3)
    n = max(n_seeds // 4, 10)
    for seed in range(n):
        rng = np.random.default_rng(seed)
        r = fit_series(
            omega, d + rng.normal(0.0, SIGMA_D / 4, d.size), sig, law="gent", rpm_rel_err=0.0, **kw
        )
        hits += [
            abs(r.law_params["Jm"] - 15.0) <= r.law_params_err["Jm"],
            abs(r.G0_Pa - G0_PA) <= r.G0_err_Pa,
            abs(r.Gamma_N_m - GAMMA_N_M) <= r.Gamma_err_N_m,
        ]
    half = 100 * np.sqrt(0.683 * 0.317 / n)
    print(
        f"coverage of the gent fit's 1-sigma errors over {n} seeds (Jm = 15, sigma_d ="
        f" {SIGMA_D / 4}; expected 68.3 % ± {half:.1f} %): Jm {100 * hits[0] / n:.1f} %,"
        f" G0 {100 * hits[1] / n:.1f} %, Gamma {100 * hits[2] / n:.1f} %"
    )


def main(argv: list[str]) -> int:
    n_seeds = int(argv[0]) if argv else 400
    table = solver.load_table()
    omega, d = truth_series(table)
    rng = np.random.default_rng(12345)
    noisy = d + rng.normal(0.0, SIGMA_D, d.size)
    sig = np.full(d.size, SIGMA_D)
    kw = dict(R0_m=R0_M, delta_rho_kg_m3=DRHO)

    fit_series(omega, noisy, sig, fe_check=False, **kw)  # warm the table cache
    med, best = timed(lambda: fit_series(omega, noisy, sig, fe_check=False, **kw), 20)
    print(
        f"forward fit, table, 10 points: median {med * 1e3:.1f} ms, best {best * 1e3:.1f} ms"
        " (target <= 200 ms)"
    )
    med, best = timed(
        lambda: fit_series(omega, noisy, sig, method="paper", coefficients="fe", **kw), 20
    )
    print(f"paper fit, fe coefficients, 10 points: median {med * 1e3:.1f} ms")

    if solver.fem_available():
        for mesh in ("coarse", "default"):
            t = time.perf_counter()
            r = fit_series(omega, noisy, sig, fe_check=True, fe_mesh=mesh, **kw)
            dt = time.perf_counter() - t
            print(
                f"forward fit + FE check ({mesh} mesh): {dt:.2f} s;"
                f" largest |d_FE - d_table| = {r.fe_check.max_abs_diff:.2e}"
            )
    else:
        print("FE check: skipped (DOLFINx not available)")

    hits = {"G0 err": 0, "Gamma err": 0, "G0 interval": 0, "Gamma interval": 0}
    pulls_G0, pulls_Gam = [], []
    t = time.perf_counter()
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        r = fit_series(
            omega, d + rng.normal(0.0, SIGMA_D, d.size), sig, fe_check=False, rpm_rel_err=0.0, **kw
        )
        pG = (r.G0_Pa - G0_PA) / r.G0_stat_err_Pa
        pS = (r.Gamma_N_m - GAMMA_N_M) / r.Gamma_stat_err_N_m
        pulls_G0.append(pG)
        pulls_Gam.append(pS)
        hits["G0 err"] += abs(pG) <= 1
        hits["Gamma err"] += abs(pS) <= 1
        hits["G0 interval"] += r.G0_interval_Pa[0] <= G0_PA <= r.G0_interval_Pa[1]
        hits["Gamma interval"] += r.Gamma_interval_N_m[0] <= GAMMA_N_M <= r.Gamma_interval_N_m[1]
    dt = time.perf_counter() - t
    half = 100 * np.sqrt(0.683 * 0.317 / n_seeds)
    print(
        f"coverage over {n_seeds} seeds (G0 = {G0_PA} Pa, Gamma = {1e3 * GAMMA_N_M} mN/m,"
        f" R0 = {1e6 * R0_M:.0f} um, sigma_d = {SIGMA_D}; expected 68.3 % ± {half:.1f} %):"
    )
    for name, n in hits.items():
        print(f"  {name:15s} {100 * n / n_seeds:5.1f} %")
    print(
        f"  pull mean/std: G0 {np.mean(pulls_G0):+.3f}/{np.std(pulls_G0):.3f},"
        f" Gamma {np.mean(pulls_Gam):+.3f}/{np.std(pulls_Gam):.3f}"
        f"  ({dt / n_seeds * 1e3:.0f} ms per fit)"
    )
    laws(n_seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
