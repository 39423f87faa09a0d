"""The rotating liquid drop (spinning-drop tensiometry): exact shapes, Vonnegut and its correction.

A drop lighter than the outer fluid, both in rigid rotation at ``omega``, gravity negligible. In
units of the apex (pole) radius of curvature ``b``, with arc length ``s`` from the pole, tangent
angle ``phi``, distance ``R`` from the axis and ``X`` along it, Young–Laplace reads

    dphi/ds = 2 - 4 alpha R**2 - sin(phi) / R,   dR/ds = cos(phi),   dX/ds = sin(phi),

``alpha = delta_rho omega**2 b**3 / (8 Gamma)``; the equator is where ``phi = pi/2``. The ODE has
the exact first integral ``sin(phi) = R - alpha R**3``, so the equatorial radius ``rho = r/b``
is the smallest root of ``alpha rho**3 - rho + 1 = 0``: ``alpha = (rho - 1) / rho**3``, closed
drops for ``0 <= alpha < 4/27`` only (``1 <= rho < 3/2``), and the Vonnegut factor is exactly
``f = Gamma / (delta_rho omega**2 r**3 / 4) = 1 / (2 (rho - 1))``. See docs/drop.md.

Two integrations: the ODE above by ``solve_ivp`` (``method="ode"``), and the first integral
as a quadrature in a variable that resolves the approach to the cylinder (``"first-integral"``).
Near ``alpha = 4/27`` the shape depends on ``log(4/27 - alpha)``: at L/D = 20 the gap
``4/27 - alpha`` is ~1e-30, below the resolution of ``alpha`` in double precision. The family is
therefore parametrised internally by ``p = rho - 1`` and ``t = 3/2 - rho`` (``p + t = 1/2``, both
held to full relative precision) and ``lam = log(p / t)``, which runs from -inf (sphere) to +inf
(cylinder) and in which L/D grows linearly for long drops (``L/D ~ lam / sqrt(3)``).

numpy/scipy only. Lengths are in units of ``b`` unless a name says otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.drop_family import (
    ALPHA_MAX,
    aspect_ratio_of_lam,
    drop_table,
    first_integral,
    lam_of_bond,
    pt_from_alpha,
    pt_from_gap,
    pt_from_lam,
    rho_alpha_gap,
    solve_lam,
    tau_max,
    zeta,
)

__all__ = [
    "ALPHA_MAX",
    "CONTOUR_POINTS",
    "DropShape",
    "alpha_for_aspect_ratio",
    "aspect_ratio_for_bond",
    "drop_for_aspect_ratio",
    "drop_profile",
    "gamma_from_shape",
    "volume_over_r3",
    "vonnegut_factor",
    "vonnegut_gamma",
    "vonnegut_log_slope",
]

#: Points of a drop's contour (uniform in arc length, pole to equator).
CONTOUR_POINTS = 129
#: Below this ``4/27 - alpha`` the ODE integrated from the pole loses accuracy (its error grows
#: like 1e-16 / gap: 2e-8 relative at 1e-8, i.e. L/D = 5.3); "auto" then uses the first integral.
ODE_MIN_GAP = 1e-8
#: Smallest L/D the inverse and the lookups accept (closer to a sphere, L/D - 1 is not resolved).
ASPECT_RATIO_MIN = 1.0 + 1e-8
#: Largest L/D of the exact inverse (``4/27 - alpha`` ~ 1e-300 there, near underflow).
ASPECT_RATIO_MAX = 200.0
METHODS = ("auto", "ode", "first-integral")

# solve_ivp tolerances (DOP853): the two integrations agree to ~1e-13 away from the cylinder.
_RTOL, _ATOL = 1e-12, 1e-14


@dataclass(frozen=True)
class DropShape:
    """One equilibrium shape of the rotating drop (lengths in units of ``b``).

    Attributes
    ----------
    alpha : float
        ``delta_rho omega**2 b**3 / (8 Gamma)`` (rounds to 4/27 for long drops: see ``alpha_gap``).
    alpha_gap : float
        ``4/27 - alpha`` to full relative precision (the shape's real parameter near the cylinder).
    equatorial_radius : float
        ``rho = r / b``, in [1, 3/2).
    length, diameter : float
        Full length ``L`` (pole to pole) and equatorial diameter ``D = 2 rho``.
    aspect_ratio : float
        ``L / D``.
    volume : float
        Volume of the whole drop, ``V / b**3`` (4 pi / 3 for the sphere).
    arc_length : float
        Meridian arc length from the pole to the equator.
    contour_rz : ndarray, shape (N, 2)
        Meridian ``(r, z)`` from the pole ``(0, L/2)`` to the equator ``(D/2, 0)``, rows at equal
        arc length (row ``j`` at ``s = j * arc_length / (N - 1)``).
    method : {"ode", "first-integral"}
        The integration that produced it.
    """

    alpha: float
    alpha_gap: float
    equatorial_radius: float
    length: float
    diameter: float
    aspect_ratio: float
    volume: float
    arc_length: float
    contour_rz: np.ndarray = field(repr=False)
    method: str

    @property
    def vonnegut_factor(self) -> float:
        """``f = Gamma / (delta_rho omega**2 r**3 / 4) = 1 / (2 alpha rho**3)`` (cylinder: 1)."""
        return 1.0 / (2.0 * self.alpha * self.equatorial_radius**3)

    @property
    def volume_over_r3(self) -> float:
        """``V / r**3`` with ``r = D / 2`` the equatorial radius."""
        return self.volume / self.equatorial_radius**3

    @property
    def equivalent_radius(self) -> float:
        """Volume-equivalent radius ``a / b = (3 V / (4 pi))**(1/3)``."""
        return (0.75 * self.volume / math.pi) ** (1.0 / 3.0)

    @property
    def bond(self) -> float:
        """Rotational Bond number ``delta_rho omega**2 a**3 / Gamma = 8 alpha (a/b)**3``."""
        return 6.0 * self.alpha * self.volume / math.pi

    def to_dict(self, *, contour: bool = False) -> dict[str, Any]:
        """Plain-JSON-ready dict of the fields and derived numbers (contour only if asked)."""
        out: dict[str, Any] = {
            "alpha": self.alpha,
            "alpha_gap": self.alpha_gap,
            "equatorial_radius": self.equatorial_radius,
            "length": self.length,
            "diameter": self.diameter,
            "aspect_ratio": self.aspect_ratio,
            "volume": self.volume,
            "arc_length": self.arc_length,
            "vonnegut_factor": self.vonnegut_factor,
            "volume_over_r3": self.volume_over_r3,
            "equivalent_radius": self.equivalent_radius,
            "bond": self.bond,
            "method": self.method,
        }
        if contour:
            out["contour_rz"] = np.asarray(self.contour_rz).tolist()
        return out


def _check_parameter(alpha: float | None, alpha_gap: float | None) -> tuple[float, float]:
    if (alpha is None) == (alpha_gap is None):
        raise ValueError("give exactly one of alpha and alpha_gap")
    if alpha is not None:
        a = float(alpha)
        if not (math.isfinite(a) and 0.0 <= a < ALPHA_MAX):
            raise ValueError(f"alpha must be in [0, 4/27) for a closed drop, got {alpha!r}")
        return pt_from_alpha(a)
    g = float(alpha_gap)  # type: ignore[arg-type]
    if not (math.isfinite(g) and 0.0 < g <= ALPHA_MAX):
        raise ValueError(f"alpha_gap = 4/27 - alpha must be in (0, 4/27], got {alpha_gap!r}")
    return pt_from_gap(g)


# --- profiles ----------------------------------------------------------------------------------


def _profile_ode(p: float, t: float, n_points: int) -> DropShape:
    from scipy.integrate import solve_ivp  # lazy: scipy is slow to import (see solver.law_table)

    _, alpha, gap = (float(v) for v in rho_alpha_gap(p, t))

    def rhs(_s, y):
        phi, r, _x, _v = y
        sin_phi = math.sin(phi)
        # at the pole (r = 0) sin(phi)/r -> dphi/ds, so dphi/ds = 2 - dphi/ds = 1
        azimuthal = sin_phi / r if r > 0.0 else 1.0
        return (
            2.0 - 4.0 * alpha * r * r - azimuthal,
            math.cos(phi),
            sin_phi,
            math.pi * r * r * sin_phi,
        )

    def equator(_s, y):
        return y[0] - 0.5 * math.pi

    equator.terminal, equator.direction = True, 1.0
    s_max = 20.0 + 4.0 * math.log(1.0 / gap)  # > the half arc length, which grows like log(1/gap)
    sol = solve_ivp(
        rhs, (0.0, s_max), np.zeros(4), method="DOP853", rtol=_RTOL, atol=_ATOL,
        events=equator, dense_output=True,
    )  # fmt: skip
    if not sol.t_events[0].size:
        raise RuntimeError(f"drop ODE: no equator before s = {s_max:g} (alpha = {alpha!r})")
    s_eq = float(sol.t_events[0][0])
    # the ODE's own equator is reported, so that the two integrations stay independent
    _, rho, x_eq, v_half = (float(v) for v in sol.y_events[0][0])
    y = sol.sol(np.linspace(0.0, s_eq, n_points))
    contour = np.column_stack([y[1], x_eq - y[2]])
    contour[0], contour[-1] = (0.0, x_eq), (rho, 0.0)
    return DropShape(
        alpha, gap, rho, 2 * x_eq, 2 * rho, x_eq / rho, 2 * v_half, s_eq, contour, "ode"
    )


def _profile_first_integral(p: float, t: float, n_points: int) -> DropShape:
    from scipy.integrate import solve_ivp  # lazy: scipy is slow to import (see solver.law_table)

    if p <= 0.0:
        raise ValueError("the first integral needs alpha > 0 (use method='ode' for the sphere)")
    rho, alpha, gap = (float(v) for v in rho_alpha_gap(p, t))
    tmax = float(tau_max(p, t))

    def rhs(u, _y):  # u = tau_max - tau: 0 at the pole
        r, h, g = first_integral(p, t, tmax - u)
        return (g, g * h, math.pi * r * r * h * g)

    sol = solve_ivp(
        rhs, (0.0, tmax), np.zeros(3), method="DOP853", rtol=_RTOL, atol=_ATOL, dense_output=True
    )
    s_eq, x_eq, v_half = (float(v) for v in sol.y[:, -1])
    # rows at equal arc length: invert s(u) by Newton (ds/du = g), from a fine-grid guess
    s_rows = np.linspace(0.0, s_eq, n_points)
    grid = np.linspace(0.0, tmax, 8 * n_points)
    u = np.interp(s_rows, sol.sol(grid)[0], grid)
    for _ in range(8):
        step = (sol.sol(u)[0] - s_rows) / first_integral(p, t, tmax - u)[2]
        u = np.clip(u - step, 0.0, tmax)
        if np.max(np.abs(step)) < 1e-13 * tmax:
            break
    contour = np.column_stack([first_integral(p, t, tmax - u)[0], x_eq - sol.sol(u)[1]])
    contour[0], contour[-1] = (0.0, x_eq), (rho, 0.0)
    return DropShape(
        alpha, gap, rho, 2 * x_eq, 2 * rho, x_eq / rho, 2 * v_half, s_eq, contour, "first-integral"
    )


def shape_from_pt(p: float, t: float, n_points: int, method: str) -> DropShape:
    """The shape of the family member ``(p, t) = (rho - 1, 3/2 - rho)`` (checks the options)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if int(n_points) < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points!r}")
    if method == "auto":
        method = "ode" if float(rho_alpha_gap(p, t)[2]) >= ODE_MIN_GAP else "first-integral"
    if method == "ode":
        return _profile_ode(p, t, int(n_points))
    return _profile_first_integral(p, t, int(n_points))


def drop_profile(
    alpha: float | None = None,
    *,
    alpha_gap: float | None = None,
    n_points: int = CONTOUR_POINTS,
    method: str = "auto",
) -> DropShape:
    """The exact shape of the rotating drop for one ``alpha`` (or ``alpha_gap = 4/27 - alpha``).

    Parameters
    ----------
    alpha : float, optional
        ``delta_rho omega**2 b**3 / (8 Gamma)`` in [0, 4/27).
    alpha_gap : float, optional
        ``4/27 - alpha`` in (0, 4/27] instead of ``alpha`` (resolves long drops, L/D > ~10).
    n_points : int, optional
        Rows of ``contour_rz`` (equal arc length, pole to equator).
    method : {"auto", "ode", "first-integral"}, optional
        ``"ode"``: ``solve_ivp`` (DOP853, rtol 1e-12) of the Young–Laplace ODE from the pole, event
        at ``phi = pi/2``; ``"first-integral"``: the quadrature of ``sin(phi) = R - alpha R**3``
        (valid to the cylinder); ``"auto"``: the ODE while ``alpha_gap >= ODE_MIN_GAP``.

    Returns
    -------
    DropShape

    Raises
    ------
    ValueError
        Both or neither of ``alpha``/``alpha_gap``, a value outside its range, a bad option.
    """
    p, t = _check_parameter(alpha, alpha_gap)
    return shape_from_pt(p, t, n_points, method)


# --- the inverse: L/D -> shape -----------------------------------------------------------------


def _check_aspect_ratio(aspect_ratio: float, *, upper: float = ASPECT_RATIO_MAX) -> float:
    x = float(aspect_ratio)
    if not (math.isfinite(x) and ASPECT_RATIO_MIN <= x <= upper):
        raise ValueError(
            f"aspect ratio L/D must be in [1 + 1e-8, {upper:g}] (a drop is longer than wide), "
            f"got {aspect_ratio!r}"
        )
    return x


def _pt_for_aspect_ratio(aspect_ratio: float) -> tuple[float, float]:
    x = _check_aspect_ratio(aspect_ratio)
    guess = float(drop_table().lam_of_zx(zeta(x - 1.0)))
    p, t = pt_from_lam(solve_lam(x, aspect_ratio_of_lam, guess))
    return float(p), float(t)


def drop_for_aspect_ratio(
    aspect_ratio: float, *, n_points: int = CONTOUR_POINTS, method: str = "auto"
) -> DropShape:
    """The exact shape with a given ``L/D`` (root of the first-integral quadrature in ``lam``).

    Parameters
    ----------
    aspect_ratio : float
        ``L / D`` in [1 + 1e-8, :data:`ASPECT_RATIO_MAX`].
    n_points, method
        As in :func:`drop_profile`.

    Returns
    -------
    DropShape
        Its ``aspect_ratio`` matches the target to ~1e-12 relative.

    Raises
    ------
    ValueError
        ``aspect_ratio`` outside its range or a bad option.
    """
    return shape_from_pt(*_pt_for_aspect_ratio(aspect_ratio), n_points, method)


def alpha_for_aspect_ratio(aspect_ratio: ArrayLike) -> NDArray:
    """``alpha`` of the drop with each given ``L/D`` (exact inverse; one root-find per value).

    Monotone: ``alpha -> 0`` as L/D -> 1 and ``alpha -> 4/27`` for long drops, where it rounds to
    4/27 in double precision from L/D ~ 11 (``drop_for_aspect_ratio(x).alpha_gap`` resolves it).

    Parameters
    ----------
    aspect_ratio : array_like
        ``L / D`` in [1 + 1e-8, :data:`ASPECT_RATIO_MAX`].

    Returns
    -------
    ndarray
    """
    x = np.asarray(aspect_ratio, dtype=float)
    out = np.empty_like(x)
    for idx in np.ndindex(x.shape):
        out[idx] = float(rho_alpha_gap(*_pt_for_aspect_ratio(x[idx]))[1])
    return out


# --- fast vectorised lookups -------------------------------------------------------------------


def _aspect_ratio_array(aspect_ratio: ArrayLike, out_of_range: str) -> tuple[NDArray, NDArray]:
    if out_of_range not in ("raise", "nan"):
        raise ValueError(f"out_of_range must be 'raise' or 'nan', got {out_of_range!r}")
    x = np.asarray(aspect_ratio, dtype=float)
    bad = ~(x >= ASPECT_RATIO_MIN)  # also NaN
    if out_of_range == "raise" and np.any(bad):
        raise ValueError("aspect ratio L/D must be >= 1 + 1e-8 (a drop is longer than wide)")
    return np.where(bad, 2.0, x), bad


def vonnegut_factor(aspect_ratio: ArrayLike, *, out_of_range: str = "raise") -> NDArray:
    """``f(L/D) = Gamma / (delta_rho omega**2 r**3 / 4)``, r = D/2 (vectorised table, 1e-8 rel).

    ``f = 1 / (2 (rho - 1))`` exactly, ``rho = r / b``. ``f -> 1`` for long drops (``f - 1`` =
    0.168 at L/D = 2, 4.1e-3 at 4, 2.2e-5 at 7) and diverges like ``1 / (2 (L/D - 1))`` toward
    the sphere, where Vonnegut's formula alone fails.

    Parameters
    ----------
    aspect_ratio : array_like
        ``L / D`` (true, i.e. across-axis lengths corrected for the refractive index), >= 1 + 1e-8.
    out_of_range : {"raise", "nan"}, optional
        What to do with values below 1 + 1e-8 (or NaN): raise ``ValueError`` or return NaN.

    Returns
    -------
    ndarray
    """
    x, bad = _aspect_ratio_array(aspect_ratio, out_of_range)
    # lam beyond the table (L/D > ~350) is continued linearly: f - 1 < 1e-260 there anyway
    f = 1.0 + np.exp(-drop_table().lam_of_zx(zeta(x - 1.0)))
    return np.where(bad, np.nan, f)


def vonnegut_log_slope(aspect_ratio: ArrayLike) -> NDArray:
    """``g = d ln f / d ln(L/D)`` of :func:`vonnegut_factor` (central difference, 1e-4 in ln):
    about −10 at L/D = 1.1, −1.7 at 1.5, −0.6 at 2, −0.03 at 4; NaN below 1 + 1e-6."""
    x = np.asarray(aspect_ratio, dtype=float)
    x = np.where(x >= 1.0 + 1e-6, np.maximum(x, (1.0 + 1e-6) * (1 + 1e-4)), np.nan)
    up, down = (vonnegut_factor(x * k, out_of_range="nan") for k in (1.0 + 1e-4, 1 / (1 + 1e-4)))
    return (np.log(up) - np.log(down)) / (2.0 * math.log1p(1e-4))


def volume_over_r3(aspect_ratio: ArrayLike, *, out_of_range: str = "raise") -> NDArray:
    """``V / r**3`` of the drop with each ``L/D`` (vectorised table, 3e-9 relative).

    4 pi / 3 for the sphere; beyond the table (L/D > ~350) the exact long-drop asymptote
    ``2 pi L/D - 4 pi / 3``. Parameters as in :func:`vonnegut_factor`.
    """
    x, bad = _aspect_ratio_array(aspect_ratio, out_of_range)
    table = drop_table()
    inside = np.minimum(x, table.aspect_ratio_top)
    v = np.exp(table.logv_of_zx(zeta(inside - 1.0))) + 2.0 * np.pi * (x - inside)
    return np.where(bad, np.nan, v)


def aspect_ratio_for_bond(
    bond: ArrayLike, *, derivative: bool = False
) -> NDArray | tuple[NDArray, NDArray]:
    """``L/D`` of the drop with rotational Bond number ``delta_rho omega**2 a**3 / Gamma``.

    ``a`` is the volume-equivalent radius; small deformation ``(L - D)/(L + D) -> bond / 16``.

    Parameters
    ----------
    bond : array_like
        In [0, ~2000] (L/D up to ~350); vectorised table lookup, 4e-9 relative.
    derivative : bool, optional
        Also return ``d(L/D) / d(log bond)`` (for fits: ``d/dlog Gamma = -``, ``d/dlog a = 3 x``).

    Returns
    -------
    ndarray or (ndarray, ndarray)
    """
    lam, dlam = lam_of_bond(bond)
    table = drop_table()
    xm1 = np.exp(table.logxm1_of_lam(lam))
    if not derivative:
        return 1.0 + xm1
    return 1.0 + xm1, xm1 * table.logxm1_of_lam(lam, 1) * dlam


# --- SI: Vonnegut and the corrected tension ----------------------------------------------------


def vonnegut_gamma(
    *, diameter_m: ArrayLike, omega_rad_s: ArrayLike, delta_rho_kg_m3: ArrayLike
) -> NDArray:
    """Vonnegut's (1942) tension ``delta_rho omega**2 r**3 / 4``, r = D/2, in N/m (vectorised).

    ``diameter_m`` is the true equatorial diameter (apparent width divided by the refractive
    index); ``delta_rho_kg_m3 = rho_fluid - rho_drop > 0``. Exact only for infinitely long drops.
    """
    r = 0.5 * np.asarray(diameter_m, dtype=float)
    return np.asarray(delta_rho_kg_m3, dtype=float) * np.asarray(omega_rad_s) ** 2 * r**3 / 4.0


def gamma_from_shape(
    *,
    length_m: ArrayLike,
    diameter_m: ArrayLike,
    omega_rad_s: ArrayLike,
    delta_rho_kg_m3: ArrayLike,
) -> NDArray:
    """Interfacial tension (N/m) from a drop's measured L, D: ``f(L/D)`` times Vonnegut.

    Parameters
    ----------
    length_m, diameter_m : array_like
        Full length along the axis and true equatorial diameter (metres).
    omega_rad_s : array_like
        Angular velocity.
    delta_rho_kg_m3 : array_like
        ``rho_fluid - rho_drop`` (> 0: the drop must be lighter).

    Returns
    -------
    ndarray
        Gamma in N/m.

    Raises
    ------
    ValueError
        A non-positive diameter or density difference, or L/D below 1 + 1e-8.
    """
    length, diameter = np.asarray(length_m, dtype=float), np.asarray(diameter_m, dtype=float)
    if np.any(~(diameter > 0)) or np.any(~(np.asarray(delta_rho_kg_m3) > 0)):
        raise ValueError(
            "diameter_m must be > 0 and delta_rho_kg_m3 = rho_fluid - rho_drop > 0 (the drop "
            "must be lighter than the outer fluid)"
        )
    raw = vonnegut_gamma(
        diameter_m=diameter, omega_rad_s=omega_rad_s, delta_rho_kg_m3=delta_rho_kg_m3
    )
    return vonnegut_factor(length / diameter) * raw
