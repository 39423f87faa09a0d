"""What ``sdt-analyze`` imports before its frame stage, and what it imports in the background
meanwhile (:mod:`sdt_pipeline.pipeline.preload`)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from sdt_pipeline.pipeline.preload import (
    FIT_MODULES,
    PRELOADED_MODULES,
    REPORT_MODULES,
    TABLE_MODULES,
    kind_modules,
)
from solver import TableRangeError
from solver.table import TABLE_PATH, ModelTable


def _run(code: str) -> None:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def test_the_pipeline_imports_no_scipy_no_matplotlib_and_no_pandas():
    # the frame stage starts as soon as these are imported: scipy, matplotlib, pandas come later
    _run(
        "import sys\n"
        "import sdt_pipeline.cli.analyze, sdt_pipeline.pipeline\n"
        "import sdt_pipeline.pipeline.frame_tasks, sdt_pipeline.pipeline.execute\n"
        "import solver.table, solver.law_table, solver.drop\n"
        "sdt_pipeline.cli.analyze.build_parser()\n"
        "heavy = ('scipy', 'matplotlib', 'pandas')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "assert not bad, bad[:10]\n"
    )


def test_a_frame_stage_worker_imports_only_what_it_measures_with():
    # what sdt-analyze's workers import (the program's module, the frame stage): their start
    # is on the run's path; the package version and TIFF reading wait until asked for
    _run(
        "import sys\n"
        "import sdt_pipeline.cli.analyze, sdt_pipeline.measure.spans\n"
        "import sdt_pipeline.recordings.mjpeg, sdt_pipeline.measure.workers as w\n"
        "bad = ('importlib.metadata', 'tifffile', 'pandas', 'scipy', 'matplotlib')\n"
        "found = [m for m in bad if m in sys.modules]\n"
        "assert not found, found\n"
    )


def test_preload_imports_the_fit_and_report_modules_and_loads_the_tables():
    _run(
        "import sys, threading\n"
        "import solver\n"
        "from sdt_pipeline.pipeline.preload import PRELOADED_MODULES, preload_report_modules\n"
        "assert solver.load_table.cache_info().currsize == 0\n"
        "assert 'sdt_pipeline.pipeline.bead' not in sys.modules\n"
        "preload_report_modules(['bead'])\n"
        "for t in threading.enumerate():\n"
        "    if t.name == 'sdt-preload':\n"
        "        t.join(timeout=240)\n"
        "missing = [m for m in PRELOADED_MODULES if m not in sys.modules]\n"
        "assert not missing, missing\n"
        "assert 'sdt_pipeline.pipeline.bead' in sys.modules  # the bead's finish steps\n"
        "assert 'sdt_pipeline.drop.finish' not in sys.modules  # no drop in this run\n"
        "assert solver.load_table.cache_info().currsize == 1\n"
        "assert solver.load_law_table.cache_info().currsize == 2  # Gent, Mooney-Rivlin\n"
        "from matplotlib.mathtext import MathTextParser\n"
        "assert MathTextParser._parser is not None  # the labels' formulas: grammar built\n"
        "from sdt_pipeline.pipeline.cache import code_fingerprint\n"
        "assert code_fingerprint.cache_info().currsize == 1  # the samples' keys' code hash\n"
    )


def test_no_step_of_a_run_imports_scipy_stats():
    # ~0.4 s of CPU to import, in every run's critical frame stage: scipy.special has it all
    _run(
        "import importlib, sys\n"
        "from sdt_pipeline.pipeline.preload import PRELOADED_MODULES, kind_modules\n"
        "extra = ('sdt_pipeline.fit.contour_windows', 'sdt_pipeline.fit.contour_checks',\n"
        "         'sdt_pipeline.fit.contour_method', 'sdt_pipeline.pipeline.contour',\n"
        "         'sdt_pipeline.report', 'sdt_pipeline.report_contour')\n"
        "for m in (*PRELOADED_MODULES, *kind_modules(['bead', 'drop']), *extra):\n"
        "    importlib.import_module(m)\n"
        "assert 'scipy.stats' not in sys.modules\n"
    )


def test_the_tables_then_the_fit_are_imported_before_the_report():
    # a recording's frame table is made during the frame stage, the fit comes first after it
    assert PRELOADED_MODULES == TABLE_MODULES + FIT_MODULES + REPORT_MODULES
    assert TABLE_MODULES == ("pandas",)
    assert any(m.startswith("scipy") for m in FIT_MODULES)
    assert all(m.startswith("matplotlib") for m in REPORT_MODULES)


def test_the_kinds_finish_modules():
    bead, drop = kind_modules(["bead"]), kind_modules(["drop"])
    assert "sdt_pipeline.pipeline.bead" in bead and "sdt_pipeline.measure.aggregate" in bead
    assert "sdt_pipeline.drop.finish" in drop and not set(bead) & set(drop)
    assert kind_modules(["bead", "drop"]) == bead + drop


def test_the_table_contour_interpolant_is_built_on_first_use():
    # as the table built it on loading before: the same interpolant, the same contours
    with np.load(TABLE_PATH, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    table = ModelTable(arrays, source=str(TABLE_PATH))
    assert "_contour_interp" not in vars(table)
    got = table.contour(0.5, 0.3)
    assert "_contour_interp" in vars(table)
    nt, nb, nc, _ = arrays["contours"].shape
    eager = RegularGridInterpolator(
        (arrays["t"], arrays["beta"]), arrays["contours"].reshape(nt, nb, nc * 2), method="cubic"
    )
    _a, b, _s, t, _bad = table._coords(0.5, 0.3, "raise")
    want = eager(np.array([[float(t), float(b)]])).reshape(-1, 2)
    want[0, 0], want[-1, 1] = 0.0, 0.0
    np.testing.assert_array_equal(got, want)
    with pytest.raises(TableRangeError):
        table.contour(1e6, 0.3)


def test_the_law_table_contour_spline_is_built_on_first_use():
    # the law tables' contours (most of their load) wait for a contour: the same spline
    from solver.law_table import LawTable, _tensor_spline, law_table_path

    path = law_table_path("gent")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    table = LawTable(arrays, source=str(path))
    assert "_contours" not in vars(table)
    q = table.coordinate(15.0)
    got = table.contour(0.5, 0.3, q)
    assert "_contours" in vars(table)
    nt, nb, nq, nc, _ = arrays["contours"].shape
    axes = (arrays["t"], np.log1p(arrays["beta"]), arrays["q"])
    eager = _tensor_spline(axes, arrays["contours"].reshape(nt, nb, nq, nc * 2))
    _a, _b, x, _at, _s, t, _bad = table._coords(0.5, 0.3, q, "raise")
    want = np.asarray(eager(np.array([[float(t), float(x), q]]))).reshape(-1, 2)
    want[0, 0], want[-1, 1] = 0.0, 0.0
    np.testing.assert_array_equal(got, want)
