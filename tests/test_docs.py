"""The documentation site builds (``make docs``: Sphinx, warnings as errors) with its API
reference and its tutorial executed on a copy of sample_frames/, figures in the page."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS_PACKAGES = ("sphinx", "numpydoc", "myst_parser")


@pytest.mark.skipif(
    any(importlib.util.find_spec(p) is None for p in DOCS_PACKAGES),
    reason="the docs packages (sphinx, numpydoc, myst-parser: the dev extra) are not installed",
)
def test_docs_build_without_warnings(tmp_path, frame_tables):
    # a copy of docs/: the build writes its generated pages and the tutorial's run beside it
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs, ignore=shutil.ignore_patterns("_build", "_generated"))
    html = tmp_path / "_build" / "html"
    # the tutorial's run (docs/_ext/sdt_tutorial.py: <build>/tutorial-run) finds the sample's
    # frames measured (sdt-analyze's frame tables); it fits, draws and writes all itself
    results = frame_tables(tmp_path / "_build" / "tutorial-run" / "results")
    seeded = set(results.glob("*/.cache/*.csv"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    build = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", docs, html],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert build.returncode == 0, build.stderr[-3000:]
    assert set(results.glob("*/.cache/*.csv")) == seeded  # no frame measured again
    pages = {p.stem for p in html.glob("*.html")}
    assert {"index", "getting-started", "video-dir", "beads", "drops", "flags"} <= pages
    assert {"tutorial", "api", "physics", "drop", "drop_analysis", "design"} <= pages
    api = (html / "api.html").read_text()
    for name in ("sdt_pipeline.analyze", "sdt_pipeline.fit_series", "sdt_pipeline.Analysis"):
        assert f'id="{name}"' in api, name
    tutorial = (html / "tutorial.html").read_text()
    assert tutorial.count("<img") >= 4 and "G0 = 6.00 ± 0.2" in tutorial  # B1: truth 6 Pa
    for image in ("B1_aspect_ratio.png", "D1_gamma_time.png"):
        assert (html / "_images" / image).stat().st_size > 10_000
    flags = (html / "flags.html").read_text()
    assert "not_equilibrated" in flags and "fitted_with_warnings" in flags
