"""The Python face of ``sdt-analyze``: :func:`analyze` a folder, get an :class:`Analysis`.

>>> import sdt_pipeline                                            # doctest: +SKIP
>>> analysis = sdt_pipeline.analyze("sample_frames", out="results", jobs=2)  # doctest: +SKIP
>>> analysis.summary[["bead", "status", "G0_Pa", "Gamma_mN_m"]]   # doctest: +SKIP
>>> analysis["B1"].fit["G0_Pa"], analysis["B1"].status            # doctest: +SKIP
>>> fig = analysis["B1"].plot_aspect_ratio()                       # doctest: +SKIP

:func:`analyze` calls the same library function as the command line
(:func:`sdt_pipeline.pipeline.session.analyze_folder`) with the same options, checked by the
same function before any work; it writes the same files, and an :class:`Analysis` reads them
back (:meth:`Analysis.load` opens the results of an earlier run, of either face).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from sdt_pipeline.errors import ConfigError
from sdt_pipeline.pipeline.outputs import read_table
from sdt_pipeline.pipeline.plan import DEFAULT_OUT_NAME
from sdt_pipeline.pipeline.run import INCOMPLETE_NAME
from sdt_pipeline.pipeline.session import analyze_folder, options_from_keywords

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sdt_pipeline.pipeline import RunResult

__all__ = ["Analysis", "SampleResult", "analyze"]


def analyze(
    video_dir: str | os.PathLike,
    out: str | os.PathLike | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **options: object,
) -> Analysis:
    """Analyse a folder of SDT recordings, as ``sdt-analyze VIDEO_DIR --out OUT`` does.

    Parameters
    ----------
    video_dir : path
        A sample folder (bead or drop) with one recording per rotation speed, or a folder of
        sample folders.
    out : path, optional
        Output folder (default ``video_dir/sdt_results``).
    progress : callable, optional
        Called with a short text after each step (a recording analysed, a sample fitted).
    **options
        Keyword-only, the options of ``sdt-analyze`` by name, checked before any work:
        ``method`` (``"forward"``, ``"paper"``), ``law`` and ``law_params`` (a dict:
        ``--law-param``), ``config`` (a shared experiment.toml), ``overlays`` (``"all"``,
        ``"best"``, ``"none"``), ``figures`` (``"png,svg"``, ``["png", "pdf"]``, ``"none"``),
        ``use_fem`` (False: ``--no-fem``), ``force``, ``jobs`` (default: three quarters of the
        cores).

    Returns
    -------
    Analysis
        The summary and every sample's tables, fit and report.

    Raises
    ------
    TypeError
        An unknown option.
    ConfigError
        A bad option value, a missing folder, settings that cannot be read (nothing analysed).
    RecordingError
        No recording with a known rpm.
    OutputLockedError
        Another run writes into ``out``.

    Notes
    -----
    A sample that fails does not raise: its status is ``"failed"`` and its ``message`` says
    why (as on the terminal). Rerunning reuses the cached results of what did not change.

    With ``jobs`` > 1 the recordings are measured in worker processes, which Python starts by
    importing the calling script again: in a script (not a notebook), call ``analyze`` under
    ``if __name__ == "__main__":``, or a worker runs the script's analysis a second time.
    """
    run_options = options_from_keywords(**options)
    plan, result = analyze_folder(video_dir, out_dir=out, options=run_options, progress=progress)
    return Analysis.load(plan.out_dir, result=result)


@dataclass(frozen=True, repr=False)
class SampleResult:
    """One sample (bead or drop) of an analysis: its tables, fit, status and files.

    Attributes
    ----------
    name : str
        The sample's folder name.
    kind : str
        ``"bead"`` or ``"drop"`` (empty when its settings did not load).
    status : str
        ``fitted``, ``fitted_with_warnings``, ``failed`` or ``skipped``.
    message : str
        Why it failed or was skipped, or its warnings.
    folder : Path
        Its results folder (``OUT/<name>``).
    frames, measurements : DataFrame or None
        ``frames.csv`` (one row per frame) and ``measurements.csv`` (one row per rpm).
    fit : dict
        ``fit.json`` (empty when the sample was not fitted): ``G0_Pa``, ``Gamma_mN_m`` and
        their errors, the inputs, settings, warnings...
    """

    name: str
    kind: str
    status: str
    message: str
    folder: Path
    frames: pd.DataFrame | None = None
    measurements: pd.DataFrame | None = None
    fit: dict = field(default_factory=dict)

    @classmethod
    def load(cls, folder: Path, row: Mapping[str, object]) -> SampleResult:
        """The sample of a summary row, its files read from ``folder``."""

        def table(name: str) -> pd.DataFrame | None:
            path = folder / name
            return read_table(path) if path.is_file() else None

        fit_path = folder / "fit.json"
        fit = json.loads(fit_path.read_text(encoding="utf-8")) if fit_path.is_file() else {}
        kind = row.get("kind")
        return cls(
            name=str(row["bead"]),
            kind="" if not isinstance(kind, str) else kind,
            status=str(row["status"]),
            message="" if not isinstance(row.get("message"), str) else str(row["message"]),
            folder=folder,
            frames=table("frames.csv"),
            measurements=table("measurements.csv"),
            fit=fit,
        )

    def __repr__(self) -> str:
        return f"SampleResult({self.name!r}, {self.kind or 'unknown kind'}, {self.status})"

    @property
    def warnings(self) -> list[dict]:
        """Its warnings as fit.json records them (``text``, ``severity``: "warning" changes
        what a number is worth, "info" does not; ``short``, ``kind``)."""
        return list(self.fit.get("sample_warnings", self.fit.get("bead_warnings", [])))

    @property
    def report_path(self) -> Path:
        """``report.html``."""
        return self.folder / "report.html"

    @property
    def figure_paths(self) -> list[Path]:
        """The report's figures as files (``figures/<name>.<format>``), sorted."""
        folder = self.folder / "figures"
        return sorted(folder.iterdir()) if folder.is_dir() else []

    @property
    def windows(self) -> pd.DataFrame | None:
        """G0(t), Γ(t) per time window of a bead fitted at one speed by the contour method
        (``contour_windows.csv``; None without one)."""
        path = self.folder / "contour_windows.csv"
        return pd.read_csv(path) if path.is_file() else None

    def plot_G0_time(self) -> Figure:
        """G0 and Γ per time window against time, with the fitted trend (a bead at one speed,
        ``--method contour``)."""
        from sdt_pipeline.figures import default_style
        from sdt_pipeline.report_contour import plot_windows

        if self.windows is None:
            raise ConfigError(f"{self.name}: no contour_windows.csv (one speed, --method contour)")
        with default_style():
            return plot_windows(self.windows)

    @property
    def is_drop(self) -> bool:
        """Whether the sample is a liquid drop."""
        return self.kind == "drop"

    def _need(self, *, drop: bool) -> pd.DataFrame:
        if not self.fit or self.measurements is None:
            raise ConfigError(f"{self.name}: not fitted ({self.status}): nothing to plot")
        if self.is_drop != drop:
            what = "a liquid drop" if self.is_drop else "a bead"
            raise ConfigError(f"{self.name}: {what}: this plot is for the other kind of sample")
        return self.measurements

    def _points(self) -> pd.DataFrame:
        """fit.json's ``points`` (columns for a bead, records for a drop) as a table."""
        return pd.DataFrame(self.fit["points"])

    def _used_rows(self, m: pd.DataFrame) -> pd.Series:
        """Which rows of the measurements entered the fit (matched on ω)."""
        points = self._points()
        used = dict(zip(points["omega_rad_s"], points["used"].astype(bool), strict=True))
        return m["omega_rad_s"].map(used).fillna(False).astype(bool)

    def _model(self):
        """The bead's fitted model at its measured speeds (from fit.json's points)."""
        import numpy as np

        import solver
        from sdt_pipeline.report_plots import ModelCurves

        m = self._need(drop=False)
        points = self._points().sort_values("omega_rad_s")
        omega = points["omega_rad_s"].to_numpy(float)
        d_fit = points["aspect_ratio_fit"].to_numpy(float)
        coefficients = self.fit.get("coefficients", "fe")
        ab = solver.ab_coefficients(coefficients if coefficients in ("fe", "paper") else "fe")
        beta = float(self.fit["beta"])
        a, b = float(ab.a(beta)), float(ab.b(beta))
        collapse = a * np.sqrt(points["alpha"].to_numpy(float)) + b
        at_rows = m["omega_rad_s"].map(dict(zip(omega, d_fit, strict=True)))
        collapse_rows = m["omega_rad_s"].map(dict(zip(omega, collapse, strict=True)))
        return ModelCurves(
            omega_rad_s=omega,
            aspect_ratio=d_fit,
            aspect_ratio_at_data=at_rows.to_numpy(float),
            collapse_at_data=collapse_rows.to_numpy(float),
            collapse_curve_x=collapse,
            collapse_curve_d=d_fit,
            label=f"fit ({self.fit.get('method', '')}) at the measured speeds",
            R0_um=float(self.fit.get("R0_um", math.nan)),
        )

    def _used(self) -> pd.DataFrame:
        m = self._need(drop=False)
        return m.assign(used_in_fit=self._used_rows(m))

    def plot_aspect_ratio(self) -> Figure:
        """A bead's d against ω with the fit (at the measured speeds) and the residuals; a
        drop's L/D against ω with the rotating-drop model at its Γ and volume."""
        from sdt_pipeline.figures import default_style

        with default_style():
            if self.is_drop:
                from sdt_pipeline.drop.report import plot_aspect_ratio_drop

                return plot_aspect_ratio_drop(self._need(drop=True), self._drop_curve())
            from sdt_pipeline.report_plots import plot_aspect_ratio

            return plot_aspect_ratio(self._used(), self._model())

    def plot_collapse(self) -> Figure:
        """A bead's d against a(β)√α + b(β) at the fitted G0, Γ (the paper's Figs. 5 and 8)."""
        from sdt_pipeline.figures import default_style
        from sdt_pipeline.report_plots import plot_collapse

        with default_style():
            return plot_collapse(self._used(), self._model())

    def plot_offset_R0(self) -> Figure:
        """A bead's offset from the axis and R0 against ω."""
        from sdt_pipeline.figures import default_style
        from sdt_pipeline.report_plots import plot_offset_R0

        with default_style():
            return plot_offset_R0(self._used(), self._model())

    def plot_gamma_omega(self) -> Figure:
        """A drop's Γ per speed against ω with its weighted mean."""
        from sdt_pipeline.drop.report import plot_gamma_omega
        from sdt_pipeline.figures import default_style

        m = self._need(drop=True)
        with default_style():
            return plot_gamma_omega(
                m,
                Gamma_mN_m=float(self.fit["Gamma_mN_m"]),
                Gamma_stat_err_mN_m=float(self.fit.get("Gamma_stat_err_mN_m", math.nan)),
            )

    def plot_gamma_time(self) -> Figure:
        """A drop's Γ of every frame against time (the plateau marked)."""
        from sdt_pipeline.drop.report import plot_gamma_time
        from sdt_pipeline.figures import default_style

        self._need(drop=True)
        with default_style():
            return plot_gamma_time(self.frames)

    def _drop_curve(self):
        import numpy as np

        from sdt_pipeline.config import DropSample
        from sdt_pipeline.drop.report import DropCurve
        from solver.drop_model import DropModel

        m = self._need(drop=True)
        radii = m["R0_um"][self._used_rows(m)]
        radius_um = float(np.nanmedian(radii.to_numpy(float))) if len(radii) else math.nan
        delta_rho = DropSample(**self.fit["inputs"]["experiment"]["sample"]).delta_rho_kg_m3
        gamma = 1e-3 * float(self.fit["Gamma_mN_m"])
        if not (math.isfinite(radius_um) and gamma > 0):
            return None
        omega = m["omega_rad_s"].to_numpy(float)
        grid = np.linspace(0.95 * omega.min(), 1.05 * omega.max(), 200)
        model = DropModel(gamma, delta_rho, 1e-6 * radius_um)
        try:
            ratio = model.aspect_ratio(grid)
        except ValueError:
            return None
        label = f"rotating drop at Γ = {1e3 * gamma:.4g} mN/m, a = {radius_um:.0f} µm"
        return DropCurve(grid, ratio, label)


@dataclass(frozen=True, repr=False)
class Analysis:
    """The results of a run: the summary and each sample by name (``analysis["B1"]``).

    Attributes
    ----------
    out_dir : Path
        The output folder.
    summary : DataFrame
        ``summary.csv``: one row per sample (``bead``, ``kind``, ``status``, ``result``,
        ``G0_Pa``, ``Gamma_mN_m``... with every digit).
    samples : dict of str to SampleResult
        Every sample of the summary, in its order.
    run : RunResult or None
        The run's outcome in memory (None for :meth:`load` of an earlier run).
    """

    out_dir: Path
    summary: pd.DataFrame
    samples: dict[str, SampleResult]
    run: RunResult | None = None

    @classmethod
    def load(cls, out_dir: str | os.PathLike, *, result: RunResult | None = None) -> Analysis:
        """The results written in ``out_dir`` (by :func:`analyze` or ``sdt-analyze``).

        ``out_dir`` may also be the video folder whose results are in its default output
        folder (``sdt_results``).

        Raises
        ------
        ConfigError
            ``out_dir`` holds no ``summary.csv`` (the message says why: no run yet, or one
            that did not finish).
        """
        out_dir = Path(out_dir)
        if (
            not (out_dir / "summary.csv").is_file()
            and (out_dir / DEFAULT_OUT_NAME / "summary.csv").is_file()
        ):
            out_dir = out_dir / DEFAULT_OUT_NAME  # the video folder: its results
        path = out_dir / "summary.csv"
        if result is not None and result.summary_error is None:
            summary = result.summary
        elif path.is_file():
            summary = read_table(path)
        elif (out_dir / INCOMPLETE_NAME).is_file():
            raise ConfigError(
                f"{path}: no summary: the run writing here did not finish ({INCOMPLETE_NAME});"
                " run sdt-analyze (or sdt_pipeline.analyze) on its video folder again to"
                " complete it (what it measured is reused)"
            )
        else:
            raise ConfigError(f"{path}: no summary here; run sdt_pipeline.analyze first")
        samples = {
            str(row["bead"]): SampleResult.load(out_dir / str(row["bead"]), row)
            for row in summary.to_dict("records")
        }
        return cls(out_dir, summary, samples, result)

    def __repr__(self) -> str:
        samples = ", ".join(f"{n}: {s.status}" for n, s in self.samples.items())
        return f"Analysis({str(self.out_dir)!r}; {samples})"

    def __getitem__(self, name: str) -> SampleResult:
        try:
            return self.samples[name]
        except KeyError:
            names = ", ".join(self.samples) or "none"
            raise KeyError(f"no sample {name!r} in this analysis (samples: {names})") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self.samples)

    def __len__(self) -> int:
        return len(self.samples)

    @property
    def strictly_fitted(self) -> bool:
        """Every sample plain ``fitted`` (as ``sdt-analyze --strict`` demands)."""
        if self.run is not None:
            return self.run.strictly_fitted
        return bool((self.summary["status"] == "fitted").all())

    @property
    def status(self) -> dict[str, str]:
        """Each sample's status by name."""
        return {name: s.status for name, s in self.samples.items()}
