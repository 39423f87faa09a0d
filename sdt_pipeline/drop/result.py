"""A liquid drop's Γ as :func:`~sdt_pipeline.drop.fit.fit_drop` gives it: the value, its
errors and their systematic parts, the checks, the points (``fit.json`` and the report's text).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd

from sdt_pipeline.display import human_name
from sdt_pipeline.drop.checks import Check
from sdt_pipeline.drop.index_error import IndexHypothesis
from sdt_pipeline.drop.stats import TrendTest, WeightedMean
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.systematics import percent, variance_share

__all__ = ["DROP_METHOD", "DropFitResult", "SystematicPart"]

#: How the per-rpm values are combined (fit.json's ``combination``).
DROP_METHOD = "weighted-mean"


@dataclass(frozen=True)
class SystematicPart:
    """One systematic error source of Γ: its input, how strongly Γ depends on it, the result.

    Attributes
    ----------
    source : str
        ``"delta_rho"``, ``"rpm"``, ``"pixel_size"``, ``"refractive_index"``, ``"edge"`` (the
        edge position's, :func:`~sdt_pipeline.drop.mean.edge_split`).
    input_rel_err : float
        Relative 1-sigma error of the input.
    sensitivity : float
        ``d ln Γ / d ln input`` (1, 2, 3 and about −3).
    rel_err : float
        ``|sensitivity| × input_rel_err``: the relative error it gives Γ.
    """

    source: str
    input_rel_err: float
    sensitivity: float
    rel_err: float

    def to_dict(self) -> dict[str, object]:
        """The fields as a JSON-ready dict."""
        return {
            "source": self.source,
            "input_rel_err": self.input_rel_err,
            "sensitivity": self.sensitivity,
            "rel_err": self.rel_err,
        }


@dataclass(frozen=True, eq=False)
class DropFitResult:
    """The interfacial tension of one liquid drop, from its per-rpm values.

    Attributes
    ----------
    Gamma_N_m, Gamma_err_N_m, Gamma_stat_err_N_m, Gamma_sys_err_N_m : float
        Γ and its 1-sigma errors: total, statistical (Birge-scaled), systematic.
    mean : WeightedMean
        The combination of the used points.
    systematic : tuple of SystematicPart
    omega_trend, time_trend : TrendTest, TrendTest or None
    index : IndexHypothesis
    checks : tuple of Check
    points : DataFrame
        One row per speed: ``recording, rpm, omega_rad_s, aspect_ratio, Gamma_mN_m,
        Gamma_err_mN_m``, the Vonnegut values and ``time_s`` when given, ``used``,
        ``normalized_residual``.
    speed_warnings : tuple of str
        One per speed left out or flagged.
    findings : tuple of Finding
        The result's own warnings as records (severity "warning"): scatter beyond the bars,
        one speed, no error bars, checks that point at a problem (kind ``check:<name>``).
    advice : str
        At small deformation, when the edge sets Γ's error: the rpm that would deform the drop
        enough (:mod:`~sdt_pipeline.drop.advice`); "" otherwise.
    """

    Gamma_N_m: float
    Gamma_err_N_m: float
    Gamma_stat_err_N_m: float
    Gamma_sys_err_N_m: float
    mean: WeightedMean
    systematic: tuple[SystematicPart, ...]
    omega_trend: TrendTest
    time_trend: TrendTest | None
    index: IndexHypothesis
    checks: tuple[Check, ...]
    points: pd.DataFrame = field(repr=False)
    speed_warnings: tuple[str, ...] = ()
    findings: tuple[Finding, ...] = ()
    method: str = DROP_METHOD
    advice: str = ""

    @property
    def fit_warnings(self) -> tuple[str, ...]:
        """The findings' messages."""
        return tuple(f.message for f in self.findings)

    @property
    def warnings(self) -> tuple[str, ...]:
        """All warnings: the speeds', then the result's."""
        return (*self.speed_warnings, *self.fit_warnings)

    @property
    def Gamma_mN_m(self) -> float:
        """Γ in mN/m."""
        return 1e3 * self.Gamma_N_m

    @property
    def Gamma_err_mN_m(self) -> float:
        """Total error of Γ in mN/m."""
        return 1e3 * self.Gamma_err_N_m

    @property
    def n_points(self) -> int:
        """Speeds in the table."""
        return len(self.points)

    @property
    def n_used(self) -> int:
        """Speeds that entered the mean."""
        return int(self.points["used"].sum())

    def share(self, part: SystematicPart) -> float:
        """The fraction of Γ's total error variance ``part`` makes."""
        return variance_share(part.rel_err * self.Gamma_N_m, self.Gamma_err_N_m)

    def systematic_text(self) -> str:
        """The systematic parts and their shares in one line (the report's): the rpm accuracy
        always, the others when given ("rpm 1 %: Γ 2 % (×2, share 80 %)")."""
        return "; ".join(
            f"{human_name(s.source)} {percent(s.input_rel_err)}: Γ {percent(s.rel_err)} "
            f"(×{s.sensitivity:.3g}, share {percent(self.share(s))})"
            for s in self.systematic
            if s.source == "rpm" or s.input_rel_err > 0
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict: Γ (mN/m) and its parts, the combination, checks and points."""
        m = self.mean
        return {
            "kind": "drop",
            "Gamma_mN_m": self.Gamma_mN_m,
            "Gamma_err_mN_m": self.Gamma_err_mN_m,
            "Gamma_stat_err_mN_m": 1e3 * self.Gamma_stat_err_N_m,
            "Gamma_sys_err_mN_m": 1e3 * self.Gamma_sys_err_N_m,
            "combination": self.method,
            "chi2": m.chi2,
            "dof": m.dof,
            "p_value": m.p_value,
            "birge_ratio": math.sqrt(m.chi2 / m.dof) if m.weighted and m.dof > 0 else math.nan,
            "stat_error_scale": m.scale,
            "weighted": m.weighted,
            "n_points": self.n_points,
            "n_used": self.n_used,
            "systematic": [{**s.to_dict(), "share": self.share(s)} for s in self.systematic],
            "omega_trend": self.omega_trend.to_dict(),
            "time_trend": None if self.time_trend is None else self.time_trend.to_dict(),
            "refractive_index_hypothesis": self.index.to_dict(),
            "checks": [c.to_dict() for c in self.checks],
            "warnings": list(self.warnings),
            "findings": [f.to_dict() for f in self.findings],
            "advice": self.advice,
            "points": self.points.to_dict(orient="records"),
        }

    def report(self) -> str:
        """A plain-text summary for a physicist."""
        m = self.mean
        lines = [
            f"Interfacial tension of a liquid drop: {self.method} of {self.n_used} of "
            f"{self.n_points} speeds",
            f"  Gamma = {self.Gamma_mN_m:.5g} ± {self.Gamma_err_mN_m:.2g} mN/m   (stat "
            f"{1e3 * self.Gamma_stat_err_N_m:.2g}, sys {1e3 * self.Gamma_sys_err_N_m:.2g})",
            f"  chi2 = {m.chi2:.4g} for {m.dof} dof (p = {m.p_value:.3g}); statistical error "
            f"scaled by {m.scale:.3g}",
            f"  systematic parts: {self.systematic_text()}",
        ]
        lines += [f"  [{c.status}] {c.name}: {c.text}" for c in self.checks]
        lines.append("  points: rpm, L/D, Gamma [mN/m], err, used")
        for row in self.points.itertuples(index=False):
            lines.append(
                f"    {row.rpm:8.1f} {row.aspect_ratio:7.4f} {row.Gamma_mN_m:10.5g}"
                f" {row.Gamma_err_mN_m:9.2g} {'yes' if row.used else 'no'}"
            )
        return "\n".join(lines)
