"""Sphinx extension: run the tutorial (``docs/tutorial/analyse_sample.py``) at build time.

It analyses a copy of the source tree's ``sample_frames/`` in ``<build>/tutorial-run/`` (kept
between builds: the analysis is cached there, so a rebuild takes seconds), writes the figures
into
``docs/_generated/tutorial/`` and the tables the page shows into
``docs/_generated/tutorial_*.md``, which ``tutorial.md`` includes. A failing tutorial fails
the build.
"""

from __future__ import annotations

import runpy
from pathlib import Path


def run_tutorial(app) -> None:
    """Run the tutorial's script; write its figures and tables for the page."""
    src = Path(app.srcdir)
    script = runpy.run_path(str(src / "tutorial" / "analyse_sample.py"))
    work = Path(app.outdir).parent / "tutorial-run"
    figures = src / "_generated" / "tutorial"
    work.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    import sdt_pipeline

    sample_frames = Path(sdt_pipeline.__file__).resolve().parents[1] / "sample_frames"
    tables = script["run"](sample_frames, work, figures)
    for name, text in tables.items():
        path = src / "_generated" / f"tutorial_{name}.md"
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def setup(app) -> dict:
    app.connect("builder-inited", run_tutorial)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
