"""The model table: FE aspect ratios and contours on a (sqrt(alpha), beta) grid, interpolated.

Grid. For each node ``beta_j`` the FE sweep runs until ``d >= D_TOP``; ``s_end(beta_j)`` is the
``sqrt(alpha)`` where it first reached it (interpolated). The table stores, on the grid
``t_i in [0, 1]`` (``sqrt(alpha) = t_i * s_end(beta_j)``):

- ``g = (d - 1) s_end**2 / alpha``, a smooth function of ``(t, beta)`` that stays finite at
  ``alpha = 0`` (so ``d = 1 + alpha g / s_end**2`` is C1 in alpha down to 0; at ``t = 0`` it is
  taken from an FE solve at ``alpha = ALPHA_LINEAR``);
- the deformed contour ``(r, z)`` at ``N_CONTOUR`` reference polar angles, pole to equator.

Interpolation: bicubic spline of ``g`` in ``(t, beta)`` and a cubic spline of ``s_end(beta)``
(both C2); contours by tensor-product cubic interpolation. This module loads and interpolates
(numpy/scipy only; scipy imported when a table is read, not with the module: see
:mod:`solver.law_table`); building a table (DOLFINx) is :mod:`solver.build`, where ``D_TOP``,
``ALPHA_LINEAR`` and the other grid settings are defined.
"""

from __future__ import annotations

import json
import math
import os
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

DATA_DIR = Path(__file__).parent / "data"
TABLE_PATH = DATA_DIR / "model_table.npz"


class TableRangeError(ValueError):
    """A table lookup outside the tabulated (alpha, beta) or d range."""


class ModelTable:
    """Interpolating view of a model table (see the module docstring for the grid).

    All methods are vectorised and broadcast their arguments. Lookups outside the table
    (``beta`` beyond ``[0, beta_max]``, ``alpha`` beyond ``alpha_max(beta)``, ``d`` beyond
    ``[1, d_max]``) raise :class:`TableRangeError`, unless ``out_of_range="nan"``.
    """

    def __init__(self, arrays: dict[str, np.ndarray], *, source: str = "") -> None:
        self._beta = np.asarray(arrays["beta"], dtype=float)
        self._t = np.asarray(arrays["t"], dtype=float)
        self._s_end = np.asarray(arrays["s_end"], dtype=float)
        self._g = np.asarray(arrays["g"], dtype=float)
        self._d = np.asarray(arrays["d"], dtype=float)
        self._contours = np.asarray(arrays["contours"], dtype=float)
        self._theta = np.asarray(arrays["theta"], dtype=float)
        self.provenance: dict[str, Any] = json.loads(str(arrays["provenance"]))
        self.provenance.setdefault("file", source)
        from scipy.interpolate import CubicSpline, RectBivariateSpline  # lazy: module docstring

        self._g_spline = RectBivariateSpline(self._t, self._beta, self._g, kx=3, ky=3, s=0)
        self._s_spline = CubicSpline(self._beta, self._s_end)
        self._ds_spline = self._s_spline.derivative()

    @cached_property
    def _contour_interp(self):
        """The contours' cubic interpolant, built when a contour is first asked for (it takes
        most of a table's load, and a fit without overlays never asks)."""
        from scipy.interpolate import RegularGridInterpolator  # lazy: see the module docstring

        nt, nb, nc, _ = self._contours.shape
        return RegularGridInterpolator(
            (self._t, self._beta), self._contours.reshape(nt, nb, nc * 2), method="cubic"
        )

    @property
    def beta_nodes(self) -> np.ndarray:
        """The tabulated beta values."""
        return self._beta.copy()

    @property
    def beta_max(self) -> float:
        """Largest tabulated beta."""
        return float(self._beta[-1])

    @property
    def d_max(self) -> float:
        """Aspect ratio reached at the top of the table, for every beta."""
        return float(np.min(self._d[-1]))

    @property
    def theta(self) -> np.ndarray:
        """Reference polar angles (from the pole) of the contour points."""
        return self._theta.copy()

    def alpha_max(self, beta) -> np.ndarray:
        """Largest tabulated alpha at ``beta`` (where d reaches the table's top)."""
        b = self._check_beta(np.asarray(beta, dtype=float), "raise")
        return self._s_spline(b) ** 2

    # ------------------------------------------------------------------ checks

    def _check_beta(self, b: np.ndarray, out_of_range: str) -> np.ndarray:
        bad = ~((b >= self._beta[0]) & (b <= self._beta[-1]))
        if np.any(bad) and out_of_range == "raise":
            raise TableRangeError(
                f"beta outside the model table's range [{self._beta[0]:g}, {self.beta_max:g}]"
                f" (got {b[bad].ravel()[0]:g})"
            )
        return np.clip(np.nan_to_num(b), self._beta[0], self._beta[-1])

    def _coords(self, alpha, beta, out_of_range: str):
        if out_of_range not in ("raise", "nan"):
            raise ValueError(f"out_of_range must be 'raise' or 'nan', got {out_of_range!r}")
        a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
        bc = self._check_beta(b, out_of_range)
        s_end = self._s_spline(bc)
        s = np.sqrt(np.clip(np.nan_to_num(a, nan=-1.0), 0.0, None))
        t = s / s_end
        bad = ~((a >= 0.0) & (t <= 1.0) & (b >= self._beta[0]) & (b <= self._beta[-1]))
        if np.any(bad) and out_of_range == "raise":
            i = np.flatnonzero(bad.ravel())[0]
            raise TableRangeError(
                f"(alpha, beta) = ({a.ravel()[i]:g}, {b.ravel()[i]:g}) is outside the model "
                f"table (alpha in [0, {s_end.ravel()[i] ** 2:.4g}] at this beta, beta in "
                f"[0, {self.beta_max:g}])"
            )
        return a, bc, s_end, np.clip(t, 0.0, 1.0), bad

    # ------------------------------------------------------------------ lookups

    def aspect_ratio(self, alpha, beta, *, out_of_range: str = "raise") -> np.ndarray:
        """Interpolated FE aspect ratio ``d(alpha, beta)`` (vectorised, broadcasting, C1).

        C1 everywhere and C2 for alpha > 0 (``d - 1`` is tabulated as ``alpha * g``).

        Parameters
        ----------
        alpha, beta : array_like
            Cauchy and elasto-capillary numbers.
        out_of_range : {"raise", "nan"}, optional
            Raise :class:`TableRangeError` for points outside the table, or return NaN there.

        Returns
        -------
        ndarray
            ``d_max / d_min``, shape of the broadcast inputs.
        """
        a, b, s_end, t, bad = self._coords(alpha, beta, out_of_range)
        g = self._g_spline.ev(t, b)
        d = 1.0 + np.clip(a, 0.0, None) * g / s_end**2
        return np.where(bad, np.nan, d)

    def gradient(self, alpha, beta, *, out_of_range: str = "raise") -> tuple[np.ndarray, ...]:
        """Partial derivatives ``(dd/dalpha, dd/dbeta)`` of :meth:`aspect_ratio`.

        Returns
        -------
        tuple of ndarray
            ``(dd_dalpha, dd_dbeta)``, shape of the broadcast inputs.
        """
        a, b, s_end, t, bad = self._coords(alpha, beta, out_of_range)
        a = np.clip(a, 0.0, None)
        g = self._g_spline.ev(t, b)
        g_t = self._g_spline.ev(t, b, dx=1)
        g_b = self._g_spline.ev(t, b, dy=1)
        s_b = self._ds_spline(b)
        # d = 1 + a g(t, b) / s_end(b)**2 with t = sqrt(a) / s_end(b)
        dd_da = (g + 0.5 * t * g_t) / s_end**2
        dt_db = -t * s_b / s_end
        dd_db = a * ((g_t * dt_db + g_b) / s_end**2 - 2.0 * g * s_b / s_end**3)
        return np.where(bad, np.nan, dd_da), np.where(bad, np.nan, dd_db)

    def alpha_for_aspect_ratio(self, d, beta, *, out_of_range: str = "raise") -> np.ndarray:
        """Inverse in alpha: the ``alpha`` at which the table gives aspect ratio ``d``.

        Parameters
        ----------
        d, beta : array_like
            Aspect ratio (>= 1) and elasto-capillary number.
        out_of_range : {"raise", "nan"}, optional
            As in :meth:`aspect_ratio`.

        Returns
        -------
        ndarray
            ``alpha`` (bisection on the monotone table to round-off).
        """
        dd, b = np.broadcast_arrays(np.asarray(d, dtype=float), np.asarray(beta, dtype=float))
        bc = self._check_beta(b, out_of_range)
        s_end = self._s_spline(bc)
        lo = np.zeros(dd.shape)
        hi = np.ones(dd.shape)
        d_top = 1.0 + self._g_spline.ev(hi, bc)  # t = 1: alpha = s_end**2
        bad = ~((dd >= 1.0) & (dd <= d_top) & (b >= self._beta[0]) & (b <= self._beta[-1]))
        if np.any(bad) and out_of_range == "raise":
            i = np.flatnonzero(bad.ravel())[0]
            raise TableRangeError(
                f"aspect ratio {dd.ravel()[i]:g} at beta = {b.ravel()[i]:g} is outside the model "
                f"table (d in [1, {d_top.ravel()[i]:.4g}])"
            )
        target = np.clip(np.nan_to_num(dd, nan=1.0), 1.0, d_top)
        # 60 bisection steps take t to round-off (2**-60); the function is cheap.
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            d_mid = 1.0 + (mid * s_end) ** 2 * self._g_spline.ev(mid, bc) / s_end**2
            below = d_mid < target
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        alpha = (0.5 * (lo + hi) * s_end) ** 2
        return np.where(bad, np.nan, alpha)

    def contour(self, alpha: float, beta: float) -> np.ndarray:
        """Interpolated deformed contour ``contour_rz`` at one ``(alpha, beta)``.

        Returns
        -------
        ndarray, shape (N, 2)
            Columns ``(r, z)`` in R0 units (``r`` across the axis, ``z`` along it), from the
            pole to the equator, at reference polar angles :attr:`theta`.
        """
        _a, b, _s_end, t, _bad = self._coords(float(alpha), float(beta), "raise")
        pt = np.array([[float(t), float(b)]])
        out = self._contour_interp(pt).reshape(-1, 2)
        out[0, 0] = 0.0
        out[-1, 1] = 0.0
        return out


@lru_cache(maxsize=4)
def load_table(path: str | os.PathLike | None = None) -> ModelTable:
    """Load (and cache) a model table; the shipped one by default.

    Raises
    ------
    FileNotFoundError
        The table file does not exist (rebuild it with ``sdt-model table``).
    """
    p = Path(TABLE_PATH if path is None else path)
    if not p.is_file():
        raise FileNotFoundError(f"model table {p} not found; build it with `sdt-model table`")
    with np.load(p, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return ModelTable(arrays, source=str(p))


def fit_ab(
    table: ModelTable, beta: float, *, d_range: tuple[float, float] = (2.5, 6.0), n: int = 201
) -> tuple[float, float]:
    """Least-squares ``d = a sqrt(alpha) + b`` over ``d`` in ``d_range`` at one ``beta``.

    Points are uniform in ``sqrt(alpha)`` between the alphas where ``d`` equals the ends of
    ``d_range`` (``n`` of them).
    """
    a_lo, a_hi = table.alpha_for_aspect_ratio(np.array(d_range), beta)
    s = np.linspace(math.sqrt(a_lo), math.sqrt(a_hi), int(n))
    d = table.aspect_ratio(s**2, beta)
    slope, intercept = np.polyfit(s, d, 1)
    return float(slope), float(intercept)
