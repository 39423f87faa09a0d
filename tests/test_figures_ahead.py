"""A bead's report figures drawn in a forked child while its fit weighs the laws
(:mod:`sdt_pipeline.pipeline.figures_ahead`, the fit's ``on_curve``): the curve they are drawn
from is the final one, the child's bytes are this process's, figures started for other
content are not taken, and a failing child leaves its figures to this process.

The forks run in a fresh interpreter: this one may have loaded MPI (no fork then)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_forking

import solver
from sdt_pipeline.fit import fit_series, omega_from_rpm


def _series():
    R0, drho, G0, gamma = 0.8e-3, 903.0, 8.0, 0.02
    omega = omega_from_rpm(np.linspace(5000.0, 15000.0, 10))
    alpha, beta = drho * R0**2 * omega**2 / G0, gamma / (G0 * R0)
    d = solver.load_law_table("mooney-rivlin").at({"c2": 0.3}).aspect_ratio(alpha, beta)
    d = d + np.random.default_rng(3).normal(0.0, 0.005, d.size)
    kw = dict(R0_m=R0, delta_rho_kg_m3=drho, fe_check=False, rpm_rel_err=0.0)
    return omega, d, np.full(d.size, 0.005), kw


def test_on_curve_has_the_final_curve_before_the_laws_are_weighed():
    omega, d, err, kw = _series()
    seen = []
    final = fit_series(omega, d, err, law_systematic=True, on_curve=seen.append, **kw)
    assert len(seen) == 1
    (first,) = seen
    assert (first.G0_Pa, first.Gamma_N_m, first.beta) == (final.G0_Pa, final.Gamma_N_m, final.beta)
    assert np.array_equal(first.predict_aspect_ratio(omega), final.predict_aspect_ratio(omega))
    assert np.array_equal(first.used, final.used)
    # the weighing added to the errors and said so; the curve's fit had not
    weighed = ("law_misfit", "laws_indistinguishable")
    assert any(f.kind in weighed for f in final.findings)
    assert not any(f.kind in weighed for f in first.findings)
    assert final.G0_err_Pa >= first.G0_err_Pa


@pytest.mark.parametrize("law", ["neo-hookean", "auto"])
def test_no_on_curve_without_a_weighing_to_come(law):
    # a law stated (its fit describes the data) or the laws compared: nothing to start early
    omega, d, err, kw = _series()
    seen = []
    fit_series(omega, d, err, law=law, law_systematic=True, on_curve=seen.append, **kw)
    assert not seen


_SETUP = """
import os, sys
from pathlib import Path
import numpy as np
import pandas as pd
from sdt_pipeline import report
from sdt_pipeline.figures import default_style, figure_formats
from sdt_pipeline.forked import can_fork
from sdt_pipeline.pipeline import figures_ahead
from sdt_pipeline.report_plots import ModelCurves

FORMATS = ("png", "svg")
omega = 2 * np.pi * np.array([6000.0, 9000.0, 12000.0]) / 60
d = 1e-3 * omega + 1.0
m = pd.DataFrame({
    "rpm": [6000.0, 9000.0, 12000.0], "omega_rad_s": omega, "aspect_ratio": d,
    "aspect_ratio_err": [0.03] * 3, "R0_um": [750.0, 751.0, 749.5], "offset_um": [3.0, 1.5, 0.9],
    "flags": ["", "", ""], "used_in_fit": [True] * 3,
})
grid = np.linspace(500.0, 1400.0, 30)
def content(label="fit (forward, test)"):
    model = ModelCurves(grid, 1e-3 * grid + 1.0, d, d, 1e-3 * grid + 1.0, 1e-3 * grid + 1.0,
                        label, 750.0)
    return report.BeadReport(bead="B1", status="fitted", measurements=m, model=model)

with default_style():
    here = {n: figure_formats(f, FORMATS) for n, f in report.bead_figures(content()).items()}
assert list(here) == ["aspect_ratio", "collapse", "offset_R0"], list(here)
if not can_fork():
    sys.exit(77)  # no fork on this machine (helpers.NO_FORK_EXIT)
out = Path("B1")
"""


def _run(code: str) -> None:
    run_forking(_SETUP + code)


def test_the_figures_drawn_ahead_are_this_processes_bytes():
    _run(
        "figures_ahead.start(out, content(), FORMATS)\n"
        "ahead = figures_ahead.pending(out, content(), FORMATS)\n"
        "assert ahead is not None and ahead.names == ('aspect_ratio', 'collapse'), ahead\n"
        "got = ahead.take()\n"
        "assert got == {n: here[n] for n in ahead.names}\n"
        "assert figures_ahead.pending(out, content(), FORMATS) is None  # taken once\n"
    )


def test_figures_started_for_other_content_are_not_taken():
    _run(
        "for other in (dict(content=content('another label')), dict(out_dir=Path('B2')),\n"
        "              dict(formats=('png',))):\n"
        "    figures_ahead.start(out, content(), FORMATS)\n"
        "    asked = dict(out_dir=out, content=content(), formats=FORMATS) | other\n"
        "    assert figures_ahead.pending(**asked) is None, other\n"
        "    assert figures_ahead.pending(out, content(), FORMATS) is None  # discarded\n"
        "figures_ahead.start(out, content(), FORMATS)\n"
        "figures_ahead.discard()\n"
        "assert figures_ahead.pending(out, content(), FORMATS) is None\n"
    )


def test_a_failing_child_leaves_its_figures_to_this_process():
    _run(
        "parent, render = os.getpid(), figures_ahead._render\n"
        "def fails_in_the_child(*args):\n"
        "    if os.getpid() != parent:\n"
        "        raise RuntimeError('the child fails')\n"
        "    return render(*args)\n"
        "figures_ahead._render = fails_in_the_child\n"
        "figures_ahead.start(out, content(), FORMATS)\n"
        "ahead = figures_ahead.pending(out, content(), FORMATS)\n"
        "assert ahead is not None\n"
        "assert ahead.take() == {n: here[n] for n in ahead.names}\n"
    )


_RUN = """
import os, sys, tempfile
from pathlib import Path
sys.path.insert(0, {tests!r})
from sample_copies import copy_bead
from sdt_pipeline.cli import analyze
from sdt_pipeline.forked import can_fork
from sdt_pipeline.pipeline import figures_ahead

if not can_fork():
    sys.exit(77)  # no fork on this machine (helpers.NO_FORK_EXIT)
tmp = Path(tempfile.mkdtemp())
bead = copy_bead(tmp / "B1")
ARGS = ["--no-fem", "--overlays", "none", "--quiet", "--jobs", "1"]

def files(out):
    folder = out / "B1"
    names = ["report.html", *sorted(p.name for p in (folder / "figures").iterdir())]
    return {{n: (folder / n if n == "report.html" else folder / "figures" / n).read_bytes()
            for n in names}}

start, taken = figures_ahead.start, []
figures_ahead.start = lambda *a: None
assert analyze.main([str(bead), "--out", str(tmp / "alone"), *ARGS]) == 0
alone = files(tmp / "alone")
figures_ahead.start = start
pending = figures_ahead.pending
figures_ahead.pending = lambda *a: taken.append(pending(*a)) or taken[-1]
assert analyze.main([str(bead), "--out", str(tmp / "ahead"), *ARGS]) == 0
assert len(taken) == 1 and taken[0] is not None, taken
assert taken[0].names == ("aspect_ratio", "collapse"), taken[0].names
assert files(tmp / "ahead") == alone
def fails(*a):
    raise RuntimeError("cannot start")
figures_ahead.start = fails  # a head start only: the fit and the report go on without it
assert analyze.main([str(bead), "--out", str(tmp / "failed"), *ARGS]) == 0
assert files(tmp / "failed") == alone
"""


def test_a_bead_run_takes_its_first_figures_from_the_child_or_draws_them():
    from pathlib import Path

    run_forking(_RUN.format(tests=str(Path(__file__).parent)))
