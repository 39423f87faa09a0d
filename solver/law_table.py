"""Model tables of the strain-energy laws with a parameter: d(alpha, beta, q) on a 3-D grid.

The neo-Hookean table (:mod:`solver.table`) has no law parameter. A law with one (Mooney–Rivlin
``c2``, Gent ``Jm``) gets a table over ``(t, beta, q)``, where ``q`` is the parameter's table
*coordinate* (:class:`LawGrid`): ``c2`` itself, and ``1/Jm`` for Gent, so that the neo-Hookean
limit ``Jm -> inf`` is the finite node ``q = 0`` (solved as neo-Hookean).

Grid (:data:`LAW_GRIDS`). ``t = sqrt(alpha) / s_end(beta, q)`` in ``[0, 1]`` as in the
neo-Hookean table. The top ``s_end`` of a column is where d reaches ``D_TOP`` (``top="d"``:
Mooney–Rivlin, which softens and always gets there; D_TOP = 8.5 at c2 = 0 down to 5.8 at
c2 = 1/2, where the default mesh's spurious boundary modes set in at d ~ 6.3 for beta = 12
while a mesh twice finer has none below 8.7) or, for a stiffening law whose d saturates
(Gent at small Jm never reaches d = 8.5), the neo-Hookean bead's ``s_end(beta)`` at every q
(``top="neo-hookean"``): the same alpha range as the neo-Hookean table, the law reaching
whatever d it reaches there (about 3.2 at Jm = 3). Nodes: beta in
:data:`LAW_BETA_NODES`; q nodes denser where d changes fastest with q (near the neo-Hookean end
for Gent, near c2 = 1/2 for Mooney–Rivlin, where the I1 term vanishes; a c2 step of 0.1 was
1.5e-3 off in d at d ~ 6 midway, 0.05 is not).

Interpolation: tensor-product cubic (not-a-knot) splines in ``(t, ln(1 + beta), q)`` of
``h = 1/g``, ``g = (d - 1) s_end**2 / alpha`` (``1/g`` is nearly linear in ``1/Jm`` and in beta
at small strain: a pilot study on a cheaper mesh put the interpolation error at ~2e-4 in d,
against ~1e-2 for g itself in ``1/Jm``), of ``s_end`` in ``(ln(1 + beta), q)``, and of the
contours. The build checks the table against fresh FE solves at random off-grid points and
records the result in the provenance (``accuracy``). This module is numpy/scipy only; building
is :mod:`solver.build`. scipy is imported where a table is read or evaluated, not with the module:
the pipeline's cache keys need only :data:`LAW_GRIDS`, before the frames are measured, and scipy
is then imported in the background (:mod:`sdt_pipeline.pipeline.preload`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from solver.law_grids import LAW_BETA_NODES, LAW_GRIDS, LawGrid, law_table_path
from solver.table import TableRangeError

if TYPE_CHECKING:
    from scipy.interpolate import BSpline, NdBSpline

__all__ = [
    "LAW_BETA_NODES",
    "LAW_GRIDS",
    "LawGrid",
    "LawTable",
    "LawTableSlice",
    "law_table_path",
    "load_law_table",
]

#: Points sharing fewer distinct beta values than this are interpolated from the bases in t and
#: in x at each point (cheap); more use the 2-D spline in (t, ln(1 + beta)).
_MAX_BASIS_BETAS = 64


def _tensor_spline(axes: tuple[np.ndarray, ...], values: np.ndarray) -> NdBSpline:
    """The tensor-product cubic not-a-knot interpolant of ``values`` on the grid ``axes``
    (trailing dimensions of ``values`` beyond ``len(axes)`` are batch dimensions)."""
    from scipy.interpolate import NdBSpline, make_interp_spline  # lazy: see the module docstring

    coef = np.asarray(values, dtype=float)
    knots = []
    for axis, x in enumerate(axes):
        spl = make_interp_spline(x, coef, k=3, axis=axis)
        coef = np.moveaxis(spl.c, 0, axis)
        knots.append(spl.t)
    return NdBSpline(tuple(knots), coef, 3, extrapolate=False)


class LawTable:
    """Interpolating view of a law table (see the module docstring for the grid).

    Lookups take the law parameter's table coordinate ``q`` (:attr:`grid`: ``c2``, or
    ``1/Jm`` for Gent); :meth:`coordinate` converts a parameter value and checks it is
    tabulated. :meth:`at` gives the 2-D view at a fixed parameter, with the interface of
    :class:`solver.ModelTable`. Outside the table: :class:`solver.TableRangeError`.
    """

    def __init__(self, arrays: Mapping[str, np.ndarray], *, source: str = "") -> None:
        self.provenance: dict[str, Any] = json.loads(str(arrays["provenance"]))
        self.provenance.setdefault("file", source)
        self._beta = np.asarray(arrays["beta"], dtype=float)
        self._t = np.asarray(arrays["t"], dtype=float)
        self._q = np.asarray(arrays["q"], dtype=float)
        self._theta = np.asarray(arrays["theta"], dtype=float)
        # the law's grid with this file's nodes (a table built on other nodes stays usable)
        self.grid = replace(LAW_GRIDS[self.provenance["law"]], nodes=tuple(self._q.tolist()))
        x = np.log1p(self._beta)
        g = np.asarray(arrays["g"], dtype=float)
        h = _tensor_spline((self._t, x, self._q), 1.0 / g)
        s_end = _tensor_spline((x, self._q), np.asarray(arrays["s_end"], dtype=float))
        # Evaluated at one q at a time (a fit has one law parameter): the coefficients are
        # contracted with the q basis (exact), then with the x basis for each distinct beta.
        from scipy.interpolate import BSpline  # lazy: see the module docstring

        (self._kt, self._kx, kq), self._ch = h.t, h.c
        self._cs = s_end.c
        self._bx = BSpline(self._kx, np.eye(len(self._kx) - 4), 3)
        self._bq = BSpline(kq, np.eye(len(kq) - 4), 3)
        self._bt = BSpline(self._kt, np.eye(len(self._kt) - 4), 3)
        self._bx1, self._bq1 = self._bx.derivative(), self._bq.derivative()
        self._bt1 = self._bt.derivative()
        self._at_q: dict[float, _AtQ] = {}
        self._contour_values = np.asarray(arrays["contours"], dtype=float)

    @cached_property
    def _contours(self) -> NdBSpline:
        """The contours' tensor spline, built when a contour is first asked for (it takes most
        of a table's load, and a fit without overlays or outlines never asks)."""
        nt, nb, nq, nc, _ = self._contour_values.shape
        values = self._contour_values.reshape(nt, nb, nq, nc * 2)
        return _tensor_spline((self._t, np.log1p(self._beta), self._q), values)

    # ------------------------------------------------------------------ the grid

    @property
    def law(self) -> str:
        """The law's name."""
        return self.grid.law

    @property
    def parameter(self) -> str:
        """The law parameter's name (``"c2"``, ``"Jm"``)."""
        return self.grid.parameter

    @property
    def q_range(self) -> tuple[float, float]:
        """The tabulated range of the coordinate q."""
        return float(self._q[0]), float(self._q[-1])

    @property
    def beta_nodes(self) -> np.ndarray:
        """The tabulated beta values."""
        return self._beta.copy()

    @property
    def beta_max(self) -> float:
        """Largest tabulated beta."""
        return float(self._beta[-1])

    @property
    def theta(self) -> np.ndarray:
        """Reference polar angles (from the pole) of the contour points."""
        return self._theta.copy()

    def coordinate(self, value: float) -> float:
        """The table coordinate of a parameter value; :class:`TableRangeError` outside the
        table (naming the law, the parameter and the tabulated range)."""
        q = self.grid.to_coordinate(value)
        lo, hi = self.q_range
        if not (math.isfinite(q) and lo <= q <= hi):
            raise TableRangeError(
                f"{self.law} {self.parameter} = {value:g} is outside the {self.law} model table"
                f" ({self.grid.range_text()})"
            )
        return q

    # ------------------------------------------------------------------ interpolation

    def _check_q(self, q: float) -> float:
        lo, hi = self.q_range
        q = float(q)
        if not lo <= q <= hi:
            raise TableRangeError(
                f"{self.law} {self.grid.coordinate} = {q:g} is outside the model table"
                f" ({self.grid.range_text()})"
            )
        return q

    def _at(self, q: float) -> _AtQ:
        """The table at one q (cached: a fit evaluates each q a few times)."""
        q = self._check_q(q)
        at = self._at_q.get(q)
        if at is None:
            if len(self._at_q) > 16:
                self._at_q.clear()
            from scipy.interpolate import BSpline  # lazy: see the module docstring

            bq, bq1 = self._bq(q), self._bq1(q)
            s = BSpline(self._kx, self._cs @ bq, 3)
            at = self._at_q[q] = _AtQ(
                q=q,
                s=s,
                s_x=s.derivative(),
                s_q=BSpline(self._kx, self._cs @ bq1, 3),
                h=self._ch @ bq,
                h_q=self._ch @ bq1,
            )
        return at

    def _coords(self, alpha, beta, q: float, out_of_range: str):
        """Broadcast inputs; x = ln(1 + beta), the table at q, s_end, t, and where outside."""
        if out_of_range not in ("raise", "nan"):
            raise ValueError(f"out_of_range must be 'raise' or 'nan', got {out_of_range!r}")
        at = self._at(q)
        a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
        inside_b = (b >= self._beta[0]) & (b <= self._beta[-1])
        x = np.log1p(np.clip(np.nan_to_num(b), self._beta[0], self._beta[-1]))
        s_end = at.s(x)
        s = np.sqrt(np.clip(np.nan_to_num(a, nan=-1.0), 0.0, None))
        t = s / s_end
        bad = ~((a >= 0.0) & (t <= 1.0) & inside_b)
        if np.any(bad) and out_of_range == "raise":
            i = np.flatnonzero(bad.ravel())[0]
            raise TableRangeError(
                f"(alpha, beta) = ({a.ravel()[i]:g}, {b.ravel()[i]:g}) is outside the {self.law}"
                f" model table at {self.grid.coordinate} = {at.q:g} (alpha in [0,"
                f" {s_end.ravel()[i] ** 2:.4g}] at this beta, beta in [0, {self.beta_max:g}])"
            )
        return a, b, x, at, s_end, np.clip(t, 0.0, 1.0), bad

    def _h_parts(self, at: _AtQ, t: np.ndarray, x: np.ndarray, derivatives: bool):
        """h and, with ``derivatives``, (h_t, h_x, h_q) at the points (t, x), at q."""
        from scipy.interpolate import NdBSpline  # lazy: see the module docstring

        n_out = 4 if derivatives else 1
        ux, inverse = np.unique(x.ravel(), return_inverse=True)
        if ux.size > _MAX_BASIS_BETAS:
            out = [np.empty(t.shape) for _ in range(n_out)]
            coefs = [at.h, at.h, at.h, at.h_q][:n_out]
            nus = [(0, 0), (1, 0), (0, 1), (0, 0)][:n_out]
            pts = np.stack([t.ravel(), x.ravel()], axis=-1)
            for o, c, nu in zip(out, coefs, nus, strict=True):
                o.ravel()[:] = NdBSpline((self._kt, self._kx), c, 3)(pts, nu=nu)
            return out
        # h = Σ B_i(t) C_ij B_j(x): the bases at every point in one evaluation each, the
        # coefficients contracted by products (one spline call per basis, not four per beta)
        tf = t.ravel()
        bx = self._bx(ux)[inverse]
        bt = self._bt(tf)
        on_x = bt @ at.h
        flat = [np.einsum("pj,pj->p", on_x, bx)]
        if derivatives:
            flat.append(np.einsum("pj,pj->p", self._bt1(tf) @ at.h, bx))
            flat.append(np.einsum("pj,pj->p", on_x, self._bx1(ux)[inverse]))
            flat.append(np.einsum("pj,pj->p", bt @ at.h_q, bx))
        return [f.reshape(t.shape) for f in flat]

    def aspect_ratio(self, alpha, beta, q: float, *, out_of_range: str = "raise") -> np.ndarray:
        """Interpolated FE aspect ratio ``d(alpha, beta)`` at the coordinate ``q``.

        Vectorised over ``alpha`` and ``beta`` (broadcast); ``q`` is one number. ``out_of_range``
        as in :meth:`solver.ModelTable.aspect_ratio`.
        """
        a, _b, x, at, s_end, t, bad = self._coords(alpha, beta, q, out_of_range)
        (h,) = self._h_parts(at, t, x, derivatives=False)
        d = 1.0 + np.clip(a, 0.0, None) / (h * s_end**2)
        return np.where(bad, np.nan, d)

    def gradient(
        self, alpha, beta, q: float, *, out_of_range: str = "raise"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Partial derivatives ``(dd/dalpha, dd/dbeta, dd/dq)`` of :meth:`aspect_ratio`."""
        return self.value_and_gradient(alpha, beta, q, out_of_range=out_of_range)[1:]

    def value_and_gradient(
        self, alpha, beta, q: float, *, out_of_range: str = "raise"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(d, dd/dalpha, dd/dbeta, dd/dq)`` in one evaluation (what a fit's step needs)."""
        a, b, x, at, s_end, t, bad = self._coords(alpha, beta, q, out_of_range)
        a = np.clip(a, 0.0, None)
        h, h_t, h_x, h_q = self._h_parts(at, t, x, derivatives=True)
        s_x, s_q = at.s_x(x), at.s_q(x)
        # d = 1 + a g / s**2 with g = 1/h(t, x, q), t = sqrt(a) / s(x, q), x = ln(1 + b)
        g = 1.0 / h
        g_t, g_x, g_q = (-hh * g**2 for hh in (h_t, h_x, h_q))
        dd_da = (g + 0.5 * t * g_t) / s_end**2

        def along(g_y: np.ndarray, s_y: np.ndarray) -> np.ndarray:
            return a * ((g_t * (-t * s_y / s_end) + g_y) / s_end**2 - 2.0 * g * s_y / s_end**3)

        dd_db = along(g_x, s_x) / (1.0 + np.clip(b, self._beta[0], self._beta[-1]))
        dd_dq = along(g_q, s_q)
        d = 1.0 + a * g / s_end**2
        return tuple(np.where(bad, np.nan, v) for v in (d, dd_da, dd_db, dd_dq))

    def alpha_max(self, beta, q: float) -> np.ndarray:
        """Largest tabulated alpha at ``beta`` and ``q``."""
        b = np.asarray(beta, dtype=float)
        if np.any(~((b >= self._beta[0]) & (b <= self._beta[-1]))):
            raise TableRangeError(f"beta outside the {self.law} model table [0, {self.beta_max:g}]")
        return self._at(q).s(np.log1p(b)) ** 2

    def d_max(self, q: float) -> float:
        """Aspect ratio reached at the top of the table at ``q``, for every beta."""
        b = self._beta
        return float(np.min(self.aspect_ratio(self.alpha_max(b, q) * (1 - 1e-12), b, q)))

    def contour(self, alpha: float, beta: float, q: float) -> np.ndarray:
        """Interpolated contour ``(N, 2)`` (r, z in R0 units, pole to equator) at one point."""
        _a, _b, x, at, _s, t, _bad = self._coords(float(alpha), float(beta), q, "raise")
        out = np.asarray(self._contours(np.array([[float(t), float(x), at.q]]))).reshape(-1, 2)
        out[0, 0] = 0.0
        out[-1, 1] = 0.0
        return out

    def alpha_for_aspect_ratio(self, d, beta, q: float) -> np.ndarray:
        """Inverse in alpha at ``q`` (bisection on the monotone table to round-off)."""
        dd, b = np.broadcast_arrays(np.asarray(d, dtype=float), np.asarray(beta, dtype=float))
        a_top = self.alpha_max(b, q)
        d_top = self.aspect_ratio(a_top * (1 - 1e-12), b, q)
        if np.any(~((dd >= 1.0) & (dd <= d_top))):
            raise TableRangeError(
                f"aspect ratio outside the {self.law} model table at {self.grid.coordinate} ="
                f" {q:g} (d in [1, {float(np.min(d_top)):.4g}])"
            )
        lo, hi = np.zeros(dd.shape), np.ones(dd.shape)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = self.aspect_ratio(a_top * mid**2, b, q) < dd
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        return a_top * (0.5 * (lo + hi)) ** 2

    def at(self, law_params: Mapping[str, float]) -> LawTableSlice:
        """The 2-D view at fixed law parameters (``{"Jm": 15.0}``); TableRangeError outside."""
        if set(law_params) != {self.parameter}:
            raise ValueError(f"{self.law} takes {self.parameter!r}, got {sorted(law_params)}")
        return LawTableSlice(self, self.coordinate(law_params[self.parameter]))


@dataclass(frozen=True, eq=False)
class _AtQ:
    """A law table at one q: s_end over x = ln(1 + beta) and its partials, and the spline
    coefficients of h over (t, x) and of dh/dq."""

    q: float
    s: BSpline
    s_x: BSpline
    s_q: BSpline
    h: np.ndarray
    h_q: np.ndarray


class LawTableSlice:
    """A law table at one value of its parameter: the interface of :class:`solver.ModelTable`
    (``aspect_ratio``, ``gradient``, ``alpha_max``, ``contour``, ``alpha_for_aspect_ratio``,
    ``beta_max``, ``beta_nodes``, ``d_max``, ``theta``) and a provenance naming the law and
    the parameter's value."""

    def __init__(self, table: LawTable, q: float) -> None:
        self.table = table
        self.q = float(q)
        law, _ = table.grid.solved_law(self.q)
        value = table.grid.to_parameter(self.q)
        self.provenance: dict[str, Any] = {
            **table.provenance,
            "law": table.law,
            "law_params": {table.parameter: value},
            "solved_law": law,
        }
        self.beta_max = table.beta_max
        self.beta_nodes = table.beta_nodes
        self.theta = table.theta
        self.d_max = table.d_max(self.q)

    def aspect_ratio(self, alpha, beta, *, out_of_range: str = "raise") -> np.ndarray:
        """See :meth:`LawTable.aspect_ratio`."""
        return self.table.aspect_ratio(alpha, beta, self.q, out_of_range=out_of_range)

    def gradient(self, alpha, beta, *, out_of_range: str = "raise") -> tuple[np.ndarray, ...]:
        """``(dd/dalpha, dd/dbeta)``."""
        ga, gb, _ = self.table.gradient(alpha, beta, self.q, out_of_range=out_of_range)
        return ga, gb

    def alpha_max(self, beta) -> np.ndarray:
        """Largest tabulated alpha at ``beta``."""
        return self.table.alpha_max(beta, self.q)

    def contour(self, alpha: float, beta: float) -> np.ndarray:
        """See :meth:`LawTable.contour`."""
        return self.table.contour(alpha, beta, self.q)

    def alpha_for_aspect_ratio(self, d, beta) -> np.ndarray:
        """See :meth:`LawTable.alpha_for_aspect_ratio`."""
        return self.table.alpha_for_aspect_ratio(d, beta, self.q)


@lru_cache(maxsize=4)
def load_law_table(law: str, path: str | os.PathLike | None = None) -> LawTable:
    """Load (and cache) the table of ``law`` (the shipped one unless ``path`` is given).

    Raises
    ------
    ValueError
        ``law`` has no table (neo-Hookean: :func:`solver.load_table`).
    FileNotFoundError
        The file does not exist (build it with ``mpirun -n N sdt-model table --law LAW``).
    """
    if law not in LAW_GRIDS:
        raise ValueError(f"no law table for {law!r}: tabulated laws are {sorted(LAW_GRIDS)}")
    p = Path(law_table_path(law) if path is None else path)
    if not p.is_file():
        raise FileNotFoundError(
            f"model table {p} not found; build it with `mpirun -n N sdt-model table --law {law}`"
        )
    with np.load(p, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return LawTable(arrays, source=str(p))
