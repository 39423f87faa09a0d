"""The files of a bead and of the run: tables, ``fit.json``, overlays, the report, the summary.

Layout (``<out>`` is the plan's ``out_dir``)::

    <out>/summary.csv                 one row per bead (SUMMARY_COLUMNS)
    <out>/<bead>/frames.csv           one row per frame, all recordings
    <out>/<bead>/measurements.csv     one row per rpm
    <out>/<bead>/fit.json             FitResult.to_dict() + bead, inputs, settings, version, solver,
                                      status, bead_warnings, run
    <out>/<bead>/report.html          self-contained report
    <out>/<bead>/overlays/<recording>.png

Every file is written atomically (:mod:`sdt_pipeline.io`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

import solver
from sdt_pipeline import __version__, report
from sdt_pipeline.errors import RecordingError, SDTError
from sdt_pipeline.fit import FitResult
from sdt_pipeline.io import atomic_write, atomic_write_bytes, atomic_write_json, atomic_write_text
from sdt_pipeline.measure import BeadR0
from sdt_pipeline.overlay import overlay_contours, render_overlay_png
from sdt_pipeline.pipeline.cache import BeadAnalyses, safe_name
from sdt_pipeline.pipeline.plan import AnalyzeOptions, BeadPlan
from sdt_pipeline.pipeline.run import RunIdentity
from sdt_pipeline.pipeline.status import Issue
from sdt_pipeline.recordings import Recording
from solver.law_table import LAW_GRIDS

__all__ = ["SUMMARY_COLUMNS", "read_table"]

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = (
    "bead",
    # "bead" or "drop" ([sample] kind; empty when the settings did not load); G0, beta empty
    # for a drop
    "kind",
    "status",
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
# Points of the dense model curve d(omega) drawn in the report.
MODEL_CURVE_POINTS = 200
# A bead's result files, removed when the bead fails or is skipped (but for the tables the
# failing run wrote), so that its folder holds nothing of an earlier run.
BEAD_RESULT_FILES = ("frames.csv", "measurements.csv", "fit.json")
# The model named in solver_info["model"] and the summary's solver column.
_TABLE_MODEL = "FE model table"
_AB_MODEL = "a(beta) sqrt(alpha) + b(beta)"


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


def skipped_issues(analyses: BeadAnalyses) -> list[Issue]:
    """One informative issue per recording that could not be analysed."""
    return [
        Issue(f"skipped {name}: {why}", "info", f"skipped {name}", "recording_skipped")
        for name, why in analyses.skipped.items()
    ]


def write_frames(bead: BeadPlan, analyses: BeadAnalyses) -> pd.DataFrame | None:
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


def write_measurements(bead: BeadPlan, measurements: pd.DataFrame) -> pd.DataFrame:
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
    info = {
        "model": _TABLE_MODEL if result.method == "forward" else _AB_MODEL,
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
    if info["fe_check"]:
        return f"FE table{law} + DOLFINx check ({info['fe_check_mesh']} mesh)"
    return f"FE table{law}" if info["model"] == _TABLE_MODEL else info["model"]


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


def failed_row(name: str, message: str, warnings: Sequence[str], *, status: str = "failed") -> dict:
    """The summary row of a failed (or skipped) bead: why, including the recordings skipped on
    the way."""
    row = dict.fromkeys(SUMMARY_COLUMNS, math.nan)
    row.update(bead=name, status=status, message="; ".join([message, *warnings]))
    row.update(method="", solver="")
    row["n_rpm"] = 0
    row.pop("run_id")
    return row


def write_summary(out_dir: Path, rows: Sequence[dict], *, run_id: str) -> tuple[pd.DataFrame, Path]:
    """Write ``summary.csv`` (one row per bead of this run, ``SUMMARY_COLUMNS``, ``run_id`` in
    each); the table and its path."""
    summary = pd.DataFrame([{**r, "run_id": run_id} for r in rows], columns=list(SUMMARY_COLUMNS))
    path = out_dir / "summary.csv"
    write_csv(path, summary)
    return summary, path


# --------------------------------------------------------------------------------------------
# fit.json


def write_fit_json(
    bead: BeadPlan,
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
    its warnings with their severity (``bead_warnings``) and the ``run`` that wrote it."""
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
# overlays


def _overlay_recordings(
    bead: BeadPlan, measurements: pd.DataFrame, options: AnalyzeOptions
) -> list[Recording]:
    """The recordings to overlay: all measured ones, or the most deformed fitted one."""
    measured = {str(r) for r in measurements["recording"]}
    chosen = [r for r in bead.recordings if r.name in measured]
    if options.overlays == "none" or not chosen:
        return []
    if options.overlays == "best":
        fitted = measurements[measurements["used_in_fit"]]
        if fitted.empty:
            fitted = measurements
        best = str(fitted.loc[fitted["aspect_ratio"].idxmax(), "recording"])
        chosen = [r for r in chosen if r.name == best]
    return chosen


def _overlay_png(
    bead: BeadPlan, recording: Recording, frames: pd.DataFrame, result: FitResult
) -> bytes:
    """The overlay of one recording, as PNG.

    Raises
    ------
    RecordingError
        Why it cannot be drawn (no usable frame, the frame cannot be read again).
    """
    experiment = bead.experiment
    rows = frames[frames["recording"].astype(str) == recording.name]
    data = overlay_contours(
        recording,
        rows,
        result,
        experiment.optics,
        capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
    )
    if data is None:
        raise RecordingError("no usable frame")
    return render_overlay_png(
        data.image,
        detected_px_rc=data.detected_px_rc,
        predicted_px_rc=data.predicted_px_rc,
        pixel_size_um=experiment.optics.pixel_size_um,
        title=(
            f"{bead.name}, {recording.name}: {recording.rpm:g} rpm, frame {data.frame}; "
            f"d = {data.aspect_ratio:.3f} measured, {data.aspect_ratio_model:.3f} model"
        ),
    )


def write_overlays(
    bead: BeadPlan,
    frames: pd.DataFrame,
    measurements: pd.DataFrame,
    result: FitResult,
    options: AnalyzeOptions,
) -> tuple[list[tuple[str, bytes]], list[str]]:
    """Draw and write ``overlays/<recording>.png``; remove the overlays of earlier runs.

    Returns
    -------
    pngs : list of (str, bytes)
        (recording name, PNG content) pairs for the report.
    warnings : list of str
        One per overlay that could not be drawn, saying why.
    """
    recordings = _overlay_recordings(bead, measurements, options)
    return write_overlay_pngs(bead, recordings, lambda r: _overlay_png(bead, r, frames, result))


def write_overlay_pngs(
    bead: BeadPlan, recordings: Sequence[Recording], draw: Callable[[Recording], bytes]
) -> tuple[list[tuple[str, bytes]], list[str]]:
    """Write ``overlays/<recording>.png`` of each recording as ``draw`` makes it (a bead's or a
    drop's), a warning for each that raises an :class:`SDTError`; remove the other PNGs there.

    Returns
    -------
    pngs : list of (str, bytes)
        (recording name, PNG content) pairs for the report.
    warnings : list of str
        One per overlay that could not be drawn, saying why.
    """
    folder = bead.out_dir / "overlays"
    pngs, warnings = [], []
    written: set[str] = set()
    for recording in recordings:
        try:
            png = draw(recording)
        except SDTError as exc:
            warnings.append(f"overlay of {recording.name} not drawn: {exc}")
            log.warning("%s: overlay of %s not drawn: %s", bead.name, recording.name, exc)
            continue
        path = atomic_write_bytes(folder / f"{safe_name(recording.name)}.png", png)
        written.add(path.name)
        pngs.append((recording.name, png))
    # overlays of an earlier run with other settings or recordings would contradict the report
    if folder.is_dir():
        for old in folder.glob("*.png"):
            if old.name not in written:
                old.unlink()
    return pngs, warnings


# --------------------------------------------------------------------------------------------
# the report


def model_curves(
    measurements: pd.DataFrame, result: FitResult, R0_um: float, label: str
) -> report.ModelCurves:
    """The fitted model on a dense omega grid and at the data, for the report's figures."""
    omega = measurements["omega_rad_s"].to_numpy(float)
    if result.method == "forward":
        lo, hi = omega.min(), omega.max()
    else:  # the paper method's line holds only over the speeds it was fitted to
        used_omega = result.omega_rad_s[result.used] if result.used.any() else omega
        lo, hi = used_omega.min(), used_omega.max()
    span = hi - lo if hi > lo else hi
    grid = np.linspace(max(lo - 0.05 * span, 0.0), hi + 0.05 * span, MODEL_CURVE_POINTS)
    if grid[0] == 0.0:
        grid = grid[1:]
    coefficients = result.coefficients if result.method == "paper" else "fe"
    ab = solver.ab_coefficients(coefficients if coefficients in ("fe", "paper") else "fe")
    a, b = float(ab.a(result.beta)), float(ab.b(result.beta))
    d_grid = result.predict_aspect_ratio(grid)
    return report.ModelCurves(
        omega_rad_s=grid,
        aspect_ratio=d_grid,
        aspect_ratio_at_data=result.predict_aspect_ratio(omega),
        collapse_at_data=a * np.sqrt(result.alpha_at(omega)) + b,
        collapse_curve_x=a * np.sqrt(result.alpha_at(grid)) + b,
        collapse_curve_d=d_grid,
        label=label,
        R0_um=R0_um,
    )


def law_curves(measurements: pd.DataFrame, result: FitResult) -> tuple[report.LawCurve, ...]:
    """Every law's fitted curve when the laws were compared (none otherwise)."""
    if result.law_comparison is None:
        return ()
    omega = measurements["omega_rad_s"].to_numpy(float)
    lo, hi = omega.min(), omega.max()
    span = hi - lo if hi > lo else hi
    grid = np.linspace(max(lo - 0.05 * span, 0.0), hi + 0.05 * span, MODEL_CURVE_POINTS)
    grid = grid[grid > 0.0]
    curves = []
    for fit in result.law_comparison.fits:
        r = fit.result
        params = ", ".join(f"{k} = {v:.3g}" for k, v in r.law_params.items())
        curves.append(
            report.LawCurve(
                label=f"{r.law}{f' ({params})' if params else ''}, ΔAIC {fit.delta_aic:.1f}",
                omega_rad_s=grid,
                aspect_ratio=r.predict_aspect_ratio(grid),
                aspect_ratio_at_data=r.predict_aspect_ratio(omega),
                chosen=r.law == result.law_comparison.chosen,
            )
        )
    return tuple(curves)


def write_report(
    bead: BeadPlan,
    measurements: pd.DataFrame,
    result: FitResult,
    overlays: Sequence[tuple[str, bytes]],
    warnings: Sequence[str],
    r0: BeadR0,
    R0_source: str,
    info: dict,
    *,
    status: str = "fitted",
    status_notes: Sequence[str] = (),
    frames: pd.DataFrame | None = None,
) -> Path:
    """``report.html`` of a fitted bead (``measurements`` with its ``used_in_fit`` column);
    ``status_notes``: the warnings that change what the numbers are worth, in few words;
    ``frames``: a run's frame table, drawn on one time axis."""
    model = solver_label(info)
    page = report.render_html(
        report.BeadReport(
            bead=bead.name,
            status=status,
            status_notes=tuple(status_notes),
            headline=report.fit_headline(result),
            details=report.fit_details(
                result, r0=r0, R0_source=R0_source, experiment=bead.experiment, model=model
            ),
            warnings=tuple(warnings),
            measurements=measurements,
            model=model_curves(measurements, result, r0.R0_um, f"fit ({result.method}, {model})"),
            overlays=tuple(overlays),
            fit_text=result.report(),
            footer=report.FOOTER,
            law_curves=law_curves(measurements, result),
            law_verdict=result.law_comparison.verdict if result.law_comparison else "",
            frames=frames,
        )
    )
    return atomic_write_text(bead.out_dir / "report.html", page)


def write_failure_report(
    bead: BeadPlan,
    message: str,
    warnings: Sequence[str],
    measurements: pd.DataFrame | None,
    *,
    status: str = "failed",
) -> Path:
    """``report.html`` of a bead that failed (or was skipped): why, its warnings and what was
    measured."""
    page = report.render_html(
        report.BeadReport(
            bead=bead.name,
            status=status,
            headline=(("error" if status == "failed" else "skipped", message),),
            warnings=tuple(warnings),
            measurements=measurements,
            footer=report.FOOTER,
        )
    )
    return atomic_write_text(bead.out_dir / "report.html", page)
