"""The settings of a synthetic liquid drop and what was written (see :mod:`~.drop`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from sdt_pipeline.synth.geometry import SynthInputError

__all__ = ["DropSample", "SynthDrop"]


@dataclass(frozen=True)
class DropSample:
    """The drop, the outer fluid and the tension: the truth an analysis should recover.

    Attributes
    ----------
    Gamma_N_m : float
        Interfacial tension (N/m); with a relaxation, its value ``Γ0`` at ``t = 0``.
    radius_um : float
        Volume-equivalent radius ``a`` of the drop (µm).
    rho_drop_kg_m3, rho_fluid_kg_m3 : float
        Densities; the drop must be lighter than the fluid.
    Gamma_final_N_m, relaxation_s : float or None
        ``Γ∞`` and ``τ`` of an exponential relaxation (both or neither).
    """

    Gamma_N_m: float
    radius_um: float
    rho_drop_kg_m3: float
    rho_fluid_kg_m3: float
    Gamma_final_N_m: float | None = None
    relaxation_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("Gamma_N_m", "radius_um", "rho_drop_kg_m3", "rho_fluid_kg_m3"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise SynthInputError(f"DropSample.{name}: must be a number > 0, got {value!r}")
        if not self.rho_drop_kg_m3 < self.rho_fluid_kg_m3:
            raise SynthInputError(
                f"DropSample: the drop ({self.rho_drop_kg_m3} kg/m3) must be lighter than the "
                f"fluid ({self.rho_fluid_kg_m3} kg/m3) to stay on the axis"
            )
        if (self.Gamma_final_N_m is None) != (self.relaxation_s is None):
            raise SynthInputError(
                "DropSample: give both Gamma_final_N_m and relaxation_s, or neither"
            )
        if self.dynamic and not (self.Gamma_final_N_m > 0 and self.relaxation_s > 0):  # type: ignore[operator]
            raise SynthInputError("DropSample: Gamma_final_N_m and relaxation_s must be > 0")

    @property
    def delta_rho_kg_m3(self) -> float:
        """``rho_fluid - rho_drop`` (> 0)."""
        return self.rho_fluid_kg_m3 - self.rho_drop_kg_m3

    @property
    def dynamic(self) -> bool:
        """Whether Γ relaxes in time."""
        return self.relaxation_s is not None

    @property
    def equilibrium_N_m(self) -> float:
        """Γ reached at long times (the constant Γ without a relaxation)."""
        return self.Gamma_final_N_m if self.Gamma_final_N_m is not None else self.Gamma_N_m

    def gamma_N_m(self, time_s: ArrayLike) -> NDArray:
        """Γ at each time (s): ``Γ∞ + (Γ0 − Γ∞) exp(−t / τ)``, or the constant Γ."""
        t = np.asarray(time_s, dtype=float)
        if not self.dynamic:
            return np.full(t.shape, self.Gamma_N_m)
        g_inf = float(self.Gamma_final_N_m)  # type: ignore[arg-type]
        return g_inf + (self.Gamma_N_m - g_inf) * np.exp(-t / float(self.relaxation_s))  # type: ignore[arg-type]

    def law(self) -> dict | None:
        """The time law for ``truth.json`` (None for a constant Γ)."""
        if not self.dynamic:
            return None
        return {
            "law": "exponential",
            "formula": "Gamma(t) = Gamma_inf + (Gamma0 - Gamma_inf) * exp(-t / tau)",
            "Gamma0_mN_m": 1e3 * self.Gamma_N_m,
            "Gamma_inf_mN_m": 1e3 * float(self.Gamma_final_N_m),  # type: ignore[arg-type]
            "tau_s": float(self.relaxation_s),  # type: ignore[arg-type]
        }


@dataclass(frozen=True)
class SynthDrop:
    """What :func:`synthesize_drop` wrote.

    Attributes
    ----------
    drop_dir : Path
        The drop's folder (recordings, ``experiment.toml``, ``truth.json``).
    truth : dict
        The content of ``truth.json``.
    frames : pandas.DataFrame
        One row per frame of every recording: ``recording, rpm`` and
        :data:`sdt_pipeline.synth.drop.DROP_FRAME_COLUMNS`.
    """

    drop_dir: Path
    truth: dict
    frames: pd.DataFrame = field(repr=False)
