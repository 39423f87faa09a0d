"""The files of a bead and of the run: tables, ``fit.json``, the report, the summary.

Layout (``<out>`` is the plan's ``out_dir``)::

    <out>/summary.csv                 one row per bead (SUMMARY_COLUMNS)
    <out>/<bead>/frames.csv           one row per frame, all recordings
    <out>/<bead>/measurements.csv     one row per rpm
    <out>/<bead>/fit.json             FitResult.to_dict() + bead, inputs, settings, version, solver,
                                      status, sample_warnings, run
    <out>/<bead>/report.html          self-contained report (pipeline.bead_report)
    <out>/<bead>/figures/<name>.png   the report's figures as files (and .svg/.pdf: --figures)
    <out>/<bead>/overlays/<recording>.png

The overlays are :mod:`~sdt_pipeline.pipeline.overlay_files`' (a liquid drop's:
:mod:`~sdt_pipeline.drop.overlays`). Every file is written atomically
(:mod:`sdt_pipeline.io`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import solver
from sdt_pipeline import __version__
from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.display import value_error
from sdt_pipeline.figures import FIGURES_DIR_NAME, save_figures
from sdt_pipeline.fit import FitResult
from sdt_pipeline.io import atomic_write, atomic_write_json
from sdt_pipeline.kinds import kind_of
from sdt_pipeline.measure import BeadR0
from sdt_pipeline.pipeline.cache import SampleAnalyses
from sdt_pipeline.pipeline.plan import AnalyzeOptions, SamplePlan
from sdt_pipeline.pipeline.run import RunIdentity
from sdt_pipeline.pipeline.status import Issue
from solver.law_table import LAW_GRIDS

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = ["SUMMARY_COLUMNS", "bead_result_text", "gamma_text", "read_table", "result_text"]

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = (
    "bead",
    # "bead" or "drop" ([sample] kind; empty when not even it could be read); G0, beta empty
    # for a drop
    "kind",
    "status",
    # the results as text by the one rule for digits (sdt_pipeline.display), as the terminal
    # line and the report show them; the columns after it keep every digit
    "result",
    "G0_Pa",
    "G0_err_Pa",
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "beta",
    "beta_err",
    "R0_um",
    "n_rpm",
    "method",
    "solver",
    "message",
    # which run wrote the row (RunIdentity.id; the same in every row)
    "run_id",
)
# A bead's result files, removed when the bead fails or is skipped (but for the tables the
# failing run wrote), so that its folder holds nothing of an earlier run.
BEAD_RESULT_FILES = (
    "frames.csv",
    "measurements.csv",
    "fit.json",
    "contour_edges.npz",
    "contour_windows.csv",
)
# The model named in solver_info["model"] (the forward method's d, the contour method's
# outlines, the paper method's d), and its short name in the summary's solver column.
_TABLE_MODEL = "FE model table"
_CONTOUR_MODEL = "FE model table's contours"
_AB_MODEL = "a(beta) sqrt(alpha) + b(beta)"
_SHORT = {_TABLE_MODEL: "FE table", _CONTOUR_MODEL: "FE table contours"}


# --------------------------------------------------------------------------------------------
# tables


def write_csv(path: Path, df: pd.DataFrame) -> Path:
    """Write ``df`` to ``path`` as CSV (no index), atomically."""
    return atomic_write(path, lambda p: df.to_csv(p, index=False))


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a CSV written by this package (floats round-trip exactly; flags stay strings)."""
    # pandas >= 3 parses floats round-trip exactly by default (its float_precision is deprecated)
    text_columns = {"recording": str, "flags": str}
    df = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=text_columns)
    if "flags" in df.columns:
        df["flags"] = df["flags"].fillna("")
    return df


def skipped_issues(analyses: SampleAnalyses) -> list[Issue]:
    """One informative issue per recording that could not be analysed."""
    return [
        Issue(f"skipped {name}: {why}", "info", f"skipped {name}", "recording_skipped")
        for name, why in analyses.skipped.items()
    ]


def write_frames(bead: SamplePlan, analyses: SampleAnalyses) -> pd.DataFrame | None:
    """The cached frame tables of the analysed recordings, concatenated and written as
    ``frames.csv`` (None when no recording could be analysed)."""
    tables = [
        read_table(analyses.cache_files[r.name])
        for r in bead.recordings
        if r.name not in analyses.skipped
    ]
    if not tables:
        return None
    frames = pd.concat(tables, ignore_index=True)
    write_csv(bead.out_dir / "frames.csv", frames)
    return frames


def write_measurements(bead: SamplePlan, measurements: pd.DataFrame) -> pd.DataFrame:
    """Write ``measurements.csv`` and return it read back: the fit reads the table as written,
    as ``sdt-fit`` would."""
    write_csv(bead.out_dir / "measurements.csv", measurements)
    return read_table(bead.out_dir / "measurements.csv")


def remove_stale_temporaries(out_dir: Path) -> None:
    """Delete the temporary files that an interrupted run left (``io.atomic_write`` names)."""
    if not out_dir.is_dir():
        return
    for tmp in out_dir.rglob(".*.tmp"):
        log.info("removing %s, left by an interrupted run", tmp)
        tmp.unlink(missing_ok=True)


def os_error_message(exc: OSError) -> str:
    """One line for an error reading or writing a bead's files: what and which file."""
    what = exc.strerror or type(exc).__name__
    where = f" ({exc.filename})" if exc.filename else ""
    return f"cannot write its results: {what}{where}"


def remove_stale_results(bead_out: Path, *, keep: Sequence[str]) -> None:
    """Remove the result files of an earlier run from a bead's folder (but those in ``keep``,
    written by this run): a failed or skipped bead shows none of an earlier fit."""
    if not bead_out.is_dir():
        return
    for name in BEAD_RESULT_FILES:
        if name not in keep:
            (bead_out / name).unlink(missing_ok=True)
    for old in (bead_out / "overlays").glob("*.png"):
        old.unlink()
    save_figures({}, bead_out / FIGURES_DIR_NAME, ())  # figures are a fitted sample's


def reported_table(measurements: pd.DataFrame, result: FitResult) -> pd.DataFrame:
    """The per-speed table as reported: ``measurements`` with ``used_in_fit``."""
    table = measurements.copy()
    table["used_in_fit"] = used_in_fit(measurements, result)
    return table


def used_in_fit(measurements: pd.DataFrame, result: FitResult) -> np.ndarray:
    """For each measurement row: did it enter the fit (matched on omega)?"""
    omega = measurements["omega_rad_s"].to_numpy(float)
    used = np.zeros(len(omega), dtype=bool)
    for w, u in zip(result.omega_rad_s, result.used, strict=True):
        used |= np.isclose(omega, w, rtol=1e-12, atol=0.0) & bool(u)
    return used


# --------------------------------------------------------------------------------------------
# summary rows and the solver description


def solver_info(result: FitResult, options: AnalyzeOptions) -> dict:
    """Which forward model produced the fit and the contours (``fit.json``'s ``solver``)."""
    models = {"forward": _TABLE_MODEL, "contour": _CONTOUR_MODEL}
    info = {
        "model": models.get(result.method, _AB_MODEL),
        "coefficients": result.coefficients,
        "table_provenance": solver.load_table().provenance,
        "fem_requested": options.use_fem,
        "fe_check": result.fe_check is not None,
    }
    if result.fe_check is not None:
        info["fe_check_mesh"] = result.fe_check.mesh
        info["fe_check_max_abs_diff"] = result.fe_check.max_abs_diff
    if result.law != "neo-hookean" or result.law_comparison is not None:
        info["law"] = result.law
        laws = [f.law for f in result.law_comparison.fits] if result.law_comparison else []
        info["law_table_provenance"] = {
            law: solver.load_law_table(law).provenance
            for law in dict.fromkeys([result.law, *laws])
            if law in LAW_GRIDS
        }
    return info


def solver_label(info: dict) -> str:
    """Short name of the model of :func:`solver_info` (summary column, report)."""
    law = f" of {info['law']}" if "law" in info else ""
    short = _SHORT.get(info["model"])
    name = info["model"] if short is None else f"{short}{law}"
    if info["fe_check"]:
        return f"{name} + DOLFINx check ({info['fe_check_mesh']} mesh)"
    return name


def result_text(row: dict) -> str:
    """The results of a summary row in words, by the one rule for digits, as its kind says
    them (``"G0 = 6.00 ± 0.20 Pa, Gamma = 28.0 ± 1.2 mN/m"``; a drop: Gamma only); empty for a
    failed or skipped row."""
    if row.get("status") not in ("fitted", "fitted_with_warnings"):
        return ""
    return kind_of(row.get("kind") or "").result_text(row)


def gamma_text(row: dict) -> str:
    """``"Gamma = 28.0 ± 1.2 mN/m"`` of a fitted summary row (every kind's)."""
    return f"Gamma = {value_error(row['Gamma_mN_m'], row['Gamma_err_mN_m'], 'mN/m')}"


def bead_result_text(row: dict) -> str:
    """A fitted bead's results in words: G0 and Γ (the bead kind's ``result_text``)."""
    return f"G0 = {value_error(row['G0_Pa'], row['G0_err_Pa'], 'Pa')}, {gamma_text(row)}"


def fitted_row(
    name: str,
    result: FitResult,
    R0_um: float,
    info: dict,
    warnings: Sequence[str],
    *,
    status: str = "fitted",
) -> dict:
    """The summary row of a fitted bead (``status``: fitted or fitted_with_warnings)."""
    return {
        "bead": name,
        "status": status,
        "G0_Pa": result.G0_Pa,
        "G0_err_Pa": result.G0_err_Pa,
        "Gamma_mN_m": result.Gamma_mN_m,
        "Gamma_err_mN_m": result.Gamma_err_mN_m,
        "beta": result.beta,
        "beta_err": result.beta_err,
        "R0_um": R0_um,
        "n_rpm": int(result.n_used),
        "method": result.method,
        "solver": solver_label(info),
        "message": "; ".join(warnings),
    }


def failed_row(
    name: str, message: str, warnings: Sequence[str], *, status: str = "failed", kind: str = ""
) -> dict:
    """The summary row of a failed (or skipped) bead or drop (``kind``): why, including the
    recordings skipped on the way."""
    row = dict.fromkeys(SUMMARY_COLUMNS, math.nan)
    row.update(
        bead=name, kind=kind, status=status, result="", message="; ".join([message, *warnings])
    )
    row.update(method="", solver="")
    row["n_rpm"] = 0
    row.pop("run_id")
    return row


def write_summary(out_dir: Path, rows: Sequence[dict], *, run_id: str) -> tuple[pd.DataFrame, Path]:
    """Write ``summary.csv`` (one row per bead of this run, ``SUMMARY_COLUMNS``, ``run_id`` in
    each); the table and its path."""
    rows = [{**r, "result": result_text(r), "run_id": run_id} for r in rows]
    summary = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    path = out_dir / "summary.csv"
    write_csv(path, summary)
    return summary, path


# --------------------------------------------------------------------------------------------
# fit.json


def write_fit_json(
    bead: SamplePlan,
    result: FitResult,
    r0: BeadR0,
    R0_source: str,
    warnings: Sequence[str],
    options: AnalyzeOptions,
    info: dict,
    *,
    status: str,
    issues: Sequence[Issue],
    run: RunIdentity,
) -> Path:
    """``fit.json``: the keys of ``sdt-fit --format json`` (``FitResult.to_dict``), then what
    produced them (``bead, inputs, settings, version, solver``), the bead's ``status``, all
    its warnings with their severity (``sample_warnings``) and the ``run`` that wrote it."""
    settings = dataclasses.asdict(bead.experiment)
    settings["sources"] = [str(p) for p in bead.experiment.sources]
    inputs = {
        "bead_dir": str(bead.bead_dir),
        "recordings": [
            {"name": r.name, "path": str(r.path), "rpm": float(r.rpm)} for r in bead.recordings
        ],
        "skipped": [w for w in warnings if w.startswith("skipped")],
        "experiment": settings,
        "R0_um": r0.R0_um,
        "R0_err_um": r0.R0_err_um,
        "R0_source": R0_source,
        # the volume check: relative spread (max - min over median) of R0 over the rpms
        "R0_spread_rel": r0.spread_rel,
        "omega_buoyancy_negligible_rad_s": r0.omega_buoyancy_rad_s,
    }
    document = {
        **result.to_dict(),
        "bead": bead.name,
        "inputs": inputs,
        "settings": {
            "method": options.method,
            "overlays": options.overlays,
            "use_fem": options.use_fem,
        },
        "version": __version__,
        "solver": info,
        "status": status,
        "sample_warnings": [i.to_dict() for i in issues],
        # the 0.1 name, kept for one release (CHANGELOG)
        "bead_warnings": [i.to_dict() for i in issues],
        "run": run.to_dict(),
    }
    return atomic_write_json(bead.out_dir / "fit.json", document)


def stamp_fit_json(bead_out: Path, run: RunIdentity) -> None:
    """Write ``run`` into a bead's ``fit.json`` kept from an earlier run (its results are
    reused: nothing they depend on changed), so that every file says which run it belongs to."""
    path = bead_out / "fit.json"
    document = json.loads(path.read_text(encoding="utf-8"))
    if document.get("run") != run.to_dict():
        document["run"] = run.to_dict()
        atomic_write_json(path, document)


# --------------------------------------------------------------------------------------------
