"""The tutorial: analyse a copy of sample_frames/ from Python, read the results, save figures.

Run by the documentation build (``docs/_ext/sdt_tutorial.py``) on every ``make docs``; the
analysis is cached in the build folder, so a rebuild takes seconds.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

import sdt_pipeline


def markdown_table(table: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (for the page)."""
    head = "| " + " | ".join(map(str, table.columns)) + " |"
    rule = "|" + " --- |" * len(table.columns)
    rows = ["| " + " | ".join(str(v) for v in row) + " |" for row in table.itertuples(False)]
    return "\n".join([head, rule, *rows]) + "\n"


def run(sample_frames: Path, work: Path, figures: Path) -> dict[str, str]:
    """Analyse a copy of ``sample_frames`` in ``work``; save figures in ``figures``; return
    the tables shown on the page, as Markdown, by name."""
    # 1. A copy of the shipped sample: results go beside the copy, not into the repository.
    copy = work / "sample_frames"
    if not copy.exists():
        shutil.copytree(sample_frames, copy, ignore=shutil.ignore_patterns("sdt_results"))

    # 2. Analyse it: the same as `sdt-analyze COPY --out WORK/results --jobs 2`.
    analysis = sdt_pipeline.analyze(copy, out=work / "results", jobs=2)

    # 3. The summary: one row per sample, every digit kept (`result` is the rounded text).
    summary = analysis.summary[["bead", "kind", "status", "result", "G0_Pa", "Gamma_mN_m"]]

    # 4. One bead: its per-rpm table, its fit (fit.json as a dict), its figures.
    b1 = analysis["B1"]
    per_rpm = b1.measurements[["rpm", "omega_rad_s", "aspect_ratio", "aspect_ratio_err", "flags"]]
    G0_Pa, Gamma_mN_m = b1.fit["G0_Pa"], b1.fit["Gamma_mN_m"]
    b1.plot_aspect_ratio().savefig(figures / "B1_aspect_ratio.png")
    b1.plot_collapse().savefig(figures / "B1_collapse.png")

    # 5. The liquid drop: Γ per speed, and every frame's Γ against time.
    d1 = analysis["D1"]
    d1.plot_gamma_omega().savefig(figures / "D1_gamma_omega.png")
    d1.plot_gamma_time().savefig(figures / "D1_gamma_time.png")

    # 6. The report's own figures are files too: B1/figures/*.png and *.svg.
    files = sorted(p.name for p in b1.figure_paths)
    return {
        "summary": markdown_table(summary),
        "B1_measurements": markdown_table(per_rpm.round(5)),
        "B1_fit": f"G0 = {G0_Pa:.4f} Pa, Γ = {Gamma_mN_m:.4f} mN/m (fit.json, every digit)\n",
        "B1_figures": ", ".join(f"`{name}`" for name in files) + "\n",
    }
