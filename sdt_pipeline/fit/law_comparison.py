"""The comparison of the elastic laws fitted to one series (``law="auto"``): :class:`LawFit`
(one law's fit and its AIC) and :class:`LawComparison` (every law and the verdict), with their
JSON form and report lines (:mod:`sdt_pipeline.fit.laws` makes them)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol


class FittedLaw(Protocol):
    """What a comparison reads of each law's fit (a :class:`~sdt_pipeline.fit.result.FitResult`:
    named here as a protocol, since ``result`` imports this module)."""

    law: str
    law_params: Mapping[str, float]
    law_params_err: Mapping[str, float]
    chi2: float
    reduced_chi2: float
    G0_Pa: float
    G0_err_Pa: float

    @property
    def Gamma_mN_m(self) -> float: ...

    @property
    def Gamma_err_mN_m(self) -> float: ...


__all__ = ["FittedLaw", "LawComparison", "LawFit"]


@dataclass(frozen=True, eq=False)
class LawFit:
    """One law's fit in a comparison: the fit, its number of fitted parameters, its AIC
    (``chi2 + 2 k``) and the difference to the smallest."""

    result: FittedLaw
    n_fitted: int
    aic: float
    delta_aic: float

    @property
    def law(self) -> str:
        """The law's name."""
        return self.result.law

    def to_dict(self, *, chosen: bool) -> dict:
        """One entry of fit.json's ``law_comparison``."""
        r = self.result
        return {
            "law": r.law,
            "chosen": chosen,
            "law_params": dict(r.law_params),
            "law_params_err": dict(r.law_params_err),
            "n_fitted_parameters": self.n_fitted,
            "chi2": r.chi2,
            "reduced_chi2": r.reduced_chi2,
            "aic": self.aic,
            "delta_aic": self.delta_aic,
            "G0_Pa": r.G0_Pa,
            "G0_err_Pa": r.G0_err_Pa,
            "Gamma_mN_m": r.Gamma_mN_m,
            "Gamma_err_mN_m": r.Gamma_err_mN_m,
        }


@dataclass(frozen=True, eq=False)
class LawComparison:
    """Every law fitted to one series, and which one the result reports.

    Attributes
    ----------
    fits : tuple of LawFit
        In the order of :data:`solver.laws.LAWS` (simplest first).
    chosen : str
        The law reported: the smallest AIC, or, when the data cannot tell the laws apart, the
        simplest of those within the threshold of it.
    indistinguishable : tuple of str
        The laws within the threshold of the smallest AIC (the best included).
    G0_spread_Pa, Gamma_spread_N_m : float
        Half the range of G0 and Gamma across ``indistinguishable`` (0 when one law): the
        model systematic, included in the reported errors.
    verdict : str
        The comparison in words.
    """

    fits: tuple[LawFit, ...]
    chosen: str
    indistinguishable: tuple[str, ...]
    G0_spread_Pa: float
    Gamma_spread_N_m: float
    verdict: str

    def fit(self, law: str) -> LawFit:
        """The fit of ``law``."""
        return next(f for f in self.fits if f.law == law)

    def to_list(self) -> list[dict]:
        """fit.json's ``law_comparison``: one entry per law."""
        return [f.to_dict(chosen=f.law == self.chosen) for f in self.fits]

    def report_lines(self) -> list[str]:
        """The comparison as lines of :meth:`FitResult.report`."""
        lines = ["  law comparison (AIC = chi2 + 2 k, the tables' accuracy with the errors):"]
        for f in self.fits:
            r = f.result
            params = ", ".join(f"{k} = {v:.4g}" for k, v in r.law_params.items())
            lines.append(
                f"    {'*' if f.law == self.chosen else ' '} {f.law:14s} dAIC {f.delta_aic:7.2f}"
                f"  chi2 {r.chi2:9.4g}  G0 {r.G0_Pa:8.4g} Pa  Gamma {r.Gamma_mN_m:8.4g} mN/m"
                + (f"  ({params})" if params else "")
            )
        lines.append(f"    {self.verdict}")
        return lines
