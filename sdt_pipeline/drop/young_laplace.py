"""The rotating Young–Laplace fit of a drop's whole contour: b, λ, the centre and the axis angle.

The model is the exact rotating-drop meridian of :mod:`solver.drop` (docs/drop.md), held by the
family variable ``λ = log(p / t)`` of :mod:`solver.drop_family` (``p = ρ − 1``, ``t = 3/2 − ρ``,
``ρ = r / b``): from −∞ (sphere) to +∞ (cylinder), with L/D linear in λ for long drops, so the
fit stays well conditioned where ``α = p / ρ³`` itself saturates at 4/27. The meridian comes from
the first integral ``sin φ = R − α R³`` in the variable τ that resolves the cylinder
(:func:`solver.drop_family.first_integral`): R is closed-form, X a Gauss–Legendre quadrature per
node interval, ~60 µs per meridian (:func:`meridian`).

Fitted: the centre ``(row, col)`` (the drop's equator on its axis), the axis angle θ (as in
:func:`sdt_pipeline.image.axis_vectors`), ``log b`` (b the apex radius in px, object side) and
λ. Residuals are the signed orthogonal distances (px, outward positive) from the edge points to
the model's *apparent* contour ``(z, y) = (b X, n b R)``: across the axis the capillary
magnifies by ``n``, so the model is stretched rather than the points shrunk, and the distances
stay in the image's own (isotropic) metric. The points are folded into the first quadrant of
the axis frame (the model is symmetric about its axis and its equator); each one's foot point is
found on the model polyline (nearest vertex, the two segments next to it, and a second-order
sag correction from the exact curvature ``κ = 1 − 3αR²``), so the residuals and their analytic
Jacobian (centre, angle and scale exactly, along the sagged curve's normal at the foot; λ by one
forward difference of the meridian) cost ~0.4 ms per evaluation for ~160 points.
Levenberg–Marquardt, with one pass that drops outliers (dust, a wall reflection), takes a step
that moves no residual by :data:`CONVERGED_PX` on the linear model, unevaluated, and stops there
(or on a rejected step lost in the cost's noise): 2-4 evaluations from a good start.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from sdt_pipeline.image.axis import axis_vectors
from sdt_pipeline.physics import robust_sigma

if TYPE_CHECKING:
    from sdt_pipeline.config import Optics
from sdt_pipeline.drop.young_laplace_meridian import (
    LAM_BOUNDS,
    Meridian,
    lam_for_aspect_ratio,
    meridian,
    meridians,
)
from solver.drop_family import pt_from_lam, rho_alpha_gap

__all__ = [
    "LAM_BOUNDS",
    "Meridian",
    "YoungLaplaceFit",
    "drop_contour_px_rc",
    "fit_young_laplace",
    "lam_for_aspect_ratio",
    "meridian",
    "model_contour_px_rc",
    "thickness_scale_px",
]

# Forward-difference step in lam for the Jacobian column of lam.
LAM_STEP = 1e-5
# Levenberg–Marquardt: evaluations at most, start damping, convergence when no residual would
# move by more than CONVERGED_PX (the step then taken on the linear model: Gauss–Newton's next
# one would be ~100 times smaller still, below 1e-5 px), outlier rejection beyond OUTLIER_NSIGMA
# robust sigmas (at least OUTLIER_MIN_PX) once converged.
MAX_ITERATIONS, START_DAMPING, CONVERGED_PX = 60, 1e-3, 1e-3
# The cost's numerical noise (the foot points' ~1e-7 px) relative to it: a rejected step that
# would have gained less than this fraction was lost in it, and the fit is at its minimum.
NOISE_COST_FRACTION = 1e-6
OUTLIER_NSIGMA, OUTLIER_MIN_PX = 4.0, 0.3
N_PARAMETERS = 5  # centre row, centre col, angle, log b, lam
# The nearest vertex is searched among every NEAREST_STRIDE-th vertex, then around it.
NEAREST_STRIDE = 8
# Profile span (px) over which thickness_scale_px fits the squared half path length.
THICKNESS_SPAN_PX = 24.0


@dataclass(frozen=True)
class _Curve:
    """The model's apparent quarter contour ``(z, y)`` px: vertices, their curvature, and each
    segment's unit direction, outward normal and length."""

    zy: np.ndarray
    kappa: np.ndarray
    unit: np.ndarray
    normal: np.ndarray
    length: np.ndarray


def _apparent_zy(m: Meridian, b: float, n: float) -> np.ndarray:
    return np.column_stack([b * m.x, n * b * m.r])


def _apparent_curve(m: Meridian, b: float, n: float) -> _Curve:
    zy = _apparent_zy(m, b, n)
    cos2 = np.maximum(1.0 - m.sin_phi**2, 0.0)
    kappa = n * m.curvature / (b * (m.sin_phi**2 + n * n * cos2) ** 1.5)
    seg = np.diff(zy, axis=0)
    length = np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-12)
    unit = seg / length[:, None]
    # the curve runs from the equator to the pole: outward is the direction turned by +90°
    normal = np.column_stack([-unit[:, 1], unit[:, 0]])
    return _Curve(zy, kappa, unit, normal, length)


@dataclass(frozen=True)
class _Foot:
    """Foot points of folded points on a curve: signed distance, normal, segment and position."""

    distance: np.ndarray
    normal: np.ndarray
    point: np.ndarray
    start: np.ndarray
    frac: np.ndarray


def _nearest_vertex(pts: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Index of each point's nearest vertex: among every NEAREST_STRIDE-th vertex first, then
    within one stride of it (the distance along a convex curve is unimodal near its minimum)."""
    m = c.shape[0]
    coarse = np.arange(0, m, NEAREST_STRIDE)
    d2 = (pts[:, :1] - c[coarse, 0]) ** 2 + (pts[:, 1:] - c[coarse, 1]) ** 2
    j0 = coarse[np.argmin(d2, axis=1)]
    window = j0[:, None] + np.arange(-NEAREST_STRIDE, NEAREST_STRIDE + 1)
    window = np.minimum(np.maximum(window, 0), m - 1)  # (np.clip's overhead: ~5 us a call)
    d2 = (pts[:, None, 0] - c[window, 0]) ** 2 + (pts[:, None, 1] - c[window, 1]) ** 2
    return window[np.arange(pts.shape[0]), np.argmin(d2, axis=1)]


def _project(pts: np.ndarray, curve: _Curve) -> _Foot:
    """Signed distances (outward +) of folded ``(z, y)`` points to the convex model polyline,
    with the sag of the true curve over each chord (second order in the vertex spacing)."""
    n_seg = curve.length.size
    j = _nearest_vertex(pts, curve.zy)
    start = np.stack([np.maximum(j - 1, 0), np.minimum(j, n_seg - 1)])  # the two segments
    a, unit, normal = curve.zy[start], curve.unit[start], curve.normal[start]
    length = curve.length[start]
    rel = pts[None] - a
    frac = np.minimum(np.maximum((rel * unit).sum(axis=2) / length, 0.0), 1.0)
    kappa = (1.0 - frac) * curve.kappa[start] + frac * curve.kappa[start + 1]
    along = (frac * length)[..., None] * unit
    sag = 0.5 * kappa * length**2 * frac * (1.0 - frac)
    foot = a + along + sag[..., None] * normal
    gap = pts[None] - foot
    dist = np.hypot(gap[..., 0], gap[..., 1]) * np.sign((gap * normal).sum(axis=2))
    k, i = np.argmin(np.abs(dist), axis=0), np.arange(pts.shape[0])
    # the normal of the curve (the chord's turned by the sag's slope) at the foot: the distance's
    # gradient, which the chord's normal misses by up to ~1 %, enough to stall the fit short of
    # its minimum (~1e-5 in Γ)
    slope = (0.5 * kappa * length * (1.0 - 2.0 * frac))[k, i]
    local = normal[k, i] - slope[:, None] * unit[k, i]
    local /= np.sqrt(1.0 + slope * slope)[:, None]
    return _Foot(dist[k, i], local, foot[k, i], start[k, i], frac[k, i])


def _moved_pair(pair: tuple[Meridian, Meridian], lam: float) -> tuple[Meridian, Meridian]:
    """``pair`` moved to a nearby ``lam`` (a last, linear step) along its own forward difference:
    ρ, α and the gap exact, the nodes to second order (~1e-12 b for steps below CONVERGED_PX)."""
    m, m_step = pair
    if lam == m.lam:
        return pair
    w = (lam - m.lam) / (m_step.lam - m.lam)
    lams = (lam, lam + (m_step.lam - m.lam))
    rho, alpha, gap = rho_alpha_gap(*pt_from_lam(np.array(lams)))

    def moved(i: int, a: Meridian) -> Meridian:
        r, x, sin_phi = (a.r + w * (m_step.r - m.r), a.x + w * (m_step.x - m.x), a.sin_phi)
        sin_phi = np.clip(sin_phi + w * (m_step.sin_phi - m.sin_phi), -1.0, 1.0)
        return Meridian(lams[i], float(rho[i]), float(alpha[i]), float(gap[i]), r, x, sin_phi)

    return moved(0, m), moved(1, m_step)


def _residuals(
    q: np.ndarray, pts_rc: np.ndarray, n: float, pair: tuple[Meridian, Meridian] | None = None
) -> tuple[np.ndarray, np.ndarray, tuple[Meridian, Meridian]]:
    """Signed distances of the points to the model ``q``, their Jacobian, and the meridians of
    ``q``'s ``lam`` and of its forward-difference step (``pair``, when already known)."""
    centre, angle, b, lam = q[:2], q[2], math.exp(q[3]), q[4]
    e_z, e_y = axis_vectors(angle)
    rel = pts_rc - centre
    z, y = rel @ e_z, rel @ e_y
    sz, sy = np.where(z < 0, -1.0, 1.0), np.where(y < 0, -1.0, 1.0)
    folded = np.column_stack([np.abs(z), np.abs(y)])
    # lam's column: the model's displacement at the foot point, by a forward difference
    step = LAM_STEP if lam + LAM_STEP <= LAM_BOUNDS[1] else -LAM_STEP
    if pair is None or pair[0].lam != lam:
        pair = tuple(meridians((lam, lam + step)))
    m, m_step = pair
    curve = _apparent_curve(m, b, n)
    foot = _project(folded, curve)
    nz, ny = sz * foot.normal[:, 0], sy * foot.normal[:, 1]  # unfolded normal, axis frame
    jac = np.empty((pts_rc.shape[0], N_PARAMETERS))
    jac[:, 0:2] = -(nz[:, None] * e_z + ny[:, None] * e_y)
    jac[:, 2] = -nz * y + ny * z
    jac[:, 3] = -(foot.point * foot.normal).sum(axis=1)
    dc = (_apparent_zy(m_step, b, n) - curve.zy) / step
    f = foot.frac[:, None]
    moved = (1.0 - f) * dc[foot.start] + f * dc[foot.start + 1]
    jac[:, 4] = -(moved * foot.normal).sum(axis=1)
    return foot.distance, jac, pair


@dataclass(frozen=True)
class YoungLaplaceFit:
    """The fitted rotating-drop contour of one frame (lengths in px: object side along the axis,
    true across it; the image across the axis is ``n`` times larger).

    Attributes
    ----------
    centre_rc : tuple[float, float]
        The drop's centre (its equator on its axis), image ``(row, col)`` px.
    axis_angle_rad : float
        Direction of the drop's axis (as :func:`sdt_pipeline.image.axis_vectors`).
    apex_radius_px : float
        ``b``, the radius of curvature at the poles.
    lam, alpha, alpha_gap, rho : float
        The family member: ``λ``, ``α = Δρω²b³/(8Γ)``, ``4/27 − α``, ``ρ = r/b``.
    aspect_ratio : float
        Its true ``L / D``.
    rms_px : float
        Rms residual of the points kept (image px).
    covariance : ndarray, shape (5, 5)
        Of (centre row, centre col, angle, log b, λ): ``s² (JᵀJ)⁻¹`` with the residual scatter
        ``s² = Σ r² / (N − 5)``.
    n_points, n_rejected, iterations : int
        Points kept, points dropped as outliers, residual evaluations.
    converged : bool
        No step left moves a residual by the fit's ``converged_px`` (:data:`CONVERGED_PX`).
    meridians : tuple of Meridian or None
        The meridians of :attr:`lam` and of its forward-difference step, when kept.
    """

    centre_rc: tuple[float, float]
    axis_angle_rad: float
    apex_radius_px: float
    lam: float
    alpha: float
    alpha_gap: float
    rho: float
    aspect_ratio: float
    rms_px: float
    covariance: np.ndarray
    n_points: int
    n_rejected: int
    iterations: int
    converged: bool
    meridians: tuple[Meridian, Meridian] | None = field(default=None, repr=False, compare=False)

    @property
    def length_px(self) -> float:
        """Full length ``L`` (px)."""
        return 2.0 * self.rho * self.apex_radius_px * self.aspect_ratio

    @property
    def diameter_px(self) -> float:
        """True equatorial diameter ``D = 2 ρ b`` (px)."""
        return 2.0 * self.rho * self.apex_radius_px

    @property
    def start(self) -> dict[str, object]:
        """The keywords that start :func:`fit_young_laplace` from this fit."""
        keys = ("centre_rc", "axis_angle_rad", "apex_radius_px", "lam", "meridians")
        return {k: getattr(self, k) for k in keys}

    def gamma_N_m(self, *, omega_rad_s: float, delta_rho_kg_m3: float, pixel_size_um: float):
        """``Γ = Δρ ω² b³ / (8 α)`` (N/m) and its standard error from :attr:`covariance`."""
        b_m = self.apex_radius_px * pixel_size_um * 1e-6
        gamma = delta_rho_kg_m3 * omega_rad_s**2 * b_m**3 / (8.0 * self.alpha)
        t = float(pt_from_lam(self.lam)[1])  # 3/2 - rho to full precision
        grad = np.array([0.0, 0.0, 0.0, 3.0, -4.0 * t * t / self.rho])  # d log Gamma / d q
        var = float(grad @ self.covariance @ grad)
        return gamma, gamma * math.sqrt(max(var, 0.0))


def thickness_scale_px(
    fit: YoungLaplaceFit,
    points_rc: np.ndarray,
    inward_rc: np.ndarray,
    *,
    refractive_index: float,
    span_px: float = THICKNESS_SPAN_PX,
) -> np.ndarray:
    """The path length's curvature scale ``ρ`` (px) on profiles through a fitted drop's edge.

    Along each profile (from ``points_rc`` along the unit vectors ``inward_rc``, image px) the
    squared half path length through the model drop is ``F(u) = r(z)² − (y/n)²``; its least
    squares quadratic over ``u ∈ [0, span_px]`` gives, at its root ``u0`` (the edge),
    ``ρ = −F′(u0) / F″``: the ``ρ`` of :func:`sdt_pipeline.image.blurred_edge`'s
    ``sqrt(u (2ρ − u))`` (NaN where ``F″ >= 0``: a flat thickness).
    """
    m = fit.meridians[0] if fit.meridians is not None else meridian(fit.lam)
    b, n = fit.apex_radius_px, float(refractive_index)
    e_z, e_y = axis_vectors(fit.axis_angle_rad)
    u = np.arange(0.0, span_px + 0.5)
    rel = np.asarray(points_rc, dtype=float) - np.asarray(fit.centre_rc)
    z0, y0, dz, dy = rel @ e_z, rel @ e_y, inward_rc @ e_z, inward_rc @ e_y
    x = np.abs(z0[:, None] + u * dz[:, None]) / b
    y = (y0[:, None] + u * dy[:, None]) / (n * b)
    f = np.interp(x, m.x, m.r**2, right=0.0) - y**2  # units of b**2
    c2, c1, c0 = np.linalg.pinv(np.vander(u, 3)) @ f.T  # least squares in u**2, u, 1
    disc = np.maximum(c1 * c1 - 4.0 * c2 * c0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        # the root nearest the start: the stable form of the quadratic formula
        u0 = np.where(np.abs(c2) > 1e-300, -2.0 * c0 / (c1 + np.sign(c1) * np.sqrt(disc)), -c0 / c1)
        rho = -(c1 + 2.0 * c2 * u0) / (2.0 * c2)
    return np.where(c2 < 0, rho, np.nan)


@dataclass
class _State:
    """Levenberg–Marquardt's parameters, residuals, Jacobian and meridians (the last two a step
    behind after a last step taken on the linear model)."""

    q: np.ndarray
    r: np.ndarray
    jac: np.ndarray
    pair: tuple[Meridian, Meridian]


def _levenberg_marquardt(
    state: _State, pts: np.ndarray, n: float, budget: int, converged_px: float
) -> tuple[_State, int, bool]:
    """Minimise the squared distances from ``state`` (evaluated on ``pts``); returns the final
    state, the evaluations made and whether it converged."""
    q, r, jac, pair = state.q, state.r, state.jac, state.pair
    cost, damping, evals = float(r @ r), START_DAMPING, 0
    while evals < budget:
        a = jac.T @ jac
        g = jac.T @ r
        step = np.linalg.solve(a + damping * np.diag(np.diag(a) + 1e-12), -g)
        trial = q + step
        trial[4] = min(max(float(trial[4]), LAM_BOUNDS[0]), LAM_BOUNDS[1])
        moved = jac @ (trial - q)
        # a step that moves no residual by converged_px: the minimum, within the numerical noise
        # of the foot points; taken on the linear model (not worth a model evaluation)
        if float(np.max(np.abs(moved))) < converged_px:
            return _State(trial, r + moved, jac, pair), evals, True
        r_t, jac_t, pair_t = _residuals(trial, pts, n)
        evals += 1
        cost_t = float(r_t @ r_t)
        if cost_t <= cost:
            q, r, jac, pair, cost = trial, r_t, jac_t, pair_t, cost_t
            damping = max(damping * 0.3, 1e-9)
            continue
        predicted = cost - float(np.sum((r + jac @ step) ** 2))
        # no step lowers the cost, or the cost's numerical noise outweighs what it would gain
        if damping > 1e8 or predicted < NOISE_COST_FRACTION * cost:
            return _State(q, r, jac, pair), evals, True
        damping *= 10.0
    return _State(q, r, jac, pair), evals, False


def fit_young_laplace(
    points_rc: np.ndarray,
    *,
    refractive_index: float,
    centre_rc: tuple[float, float],
    axis_angle_rad: float,
    apex_radius_px: float,
    lam: float,
    converged_px: float = CONVERGED_PX,
    meridians: tuple[Meridian, Meridian] | None = None,
) -> YoungLaplaceFit | None:
    """Fit the rotating Young–Laplace contour to a drop's edge points.

    Parameters
    ----------
    points_rc : ndarray, shape (N, 2)
        Edge points, image ``(row, col)`` px (apparent across the axis).
    refractive_index : float, keyword-only
        ``n``: the image is magnified by it across the axis.
    centre_rc, axis_angle_rad, apex_radius_px, lam : keyword-only
        The start: centre, axis direction, ``b`` (px) and ``λ`` (e.g. from the measured L/D by
        :func:`lam_for_aspect_ratio`).
    converged_px : float, keyword-only
        Converged when the next step would move no residual by more than this (px).
    meridians : tuple of Meridian, keyword-only, optional
        The meridians of ``lam`` and of its forward-difference step when known
        (:attr:`YoungLaplaceFit.meridians` of the fit this one starts from).

    Returns
    -------
    YoungLaplaceFit or None
        None with fewer than 12 points or a singular fit.
    """
    pts = np.asarray(points_rc, dtype=float)
    if pts.shape[0] < 12 or not apex_radius_px > 0:
        return None
    n = float(refractive_index)
    q = np.array([*centre_rc, axis_angle_rad, math.log(apex_radius_px), lam], dtype=float)
    keep = np.ones(pts.shape[0], bool)
    state = _State(q, *_residuals(q, pts, n, meridians))
    state, evals, converged = _levenberg_marquardt(state, pts, n, MAX_ITERATIONS, converged_px)
    evals_total = evals + 1
    # one pass without the outliers (dust, a reflection), from the converged model (its
    # residuals and Jacobian there are the kept points' rows)
    r = state.r
    limit = max(OUTLIER_NSIGMA * robust_sigma(r, centre=0.0), OUTLIER_MIN_PX)
    if np.any(np.abs(r) > limit) and (np.abs(r) <= limit).sum() >= 12:
        keep = np.abs(r) <= limit
        state = _State(state.q, r[keep], state.jac[keep], state.pair)
        state, evals, converged = _levenberg_marquardt(
            state, pts[keep], n, MAX_ITERATIONS, converged_px
        )
        evals_total += evals
    q, r, jac = state.q, state.r, state.jac
    pair = _moved_pair(state.pair, float(q[4]))
    m = pair[0]
    dof = max(r.size - N_PARAMETERS, 1)
    try:
        cov = np.linalg.inv(jac.T @ jac) * float(r @ r) / dof
    except np.linalg.LinAlgError:
        return None
    return YoungLaplaceFit(
        centre_rc=(float(q[0]), float(q[1])),
        axis_angle_rad=float(q[2]),
        apex_radius_px=math.exp(q[3]),
        lam=float(q[4]),
        alpha=m.alpha,
        alpha_gap=m.alpha_gap,
        rho=m.rho,
        aspect_ratio=m.aspect_ratio,
        rms_px=float(np.sqrt(np.mean(r**2))),
        covariance=cov,
        n_points=int(r.size),
        n_rejected=int((~keep).sum()),
        iterations=evals_total,
        converged=bool(converged and LAM_BOUNDS[0] < q[4] < LAM_BOUNDS[1]),
        meridians=pair,
    )


def model_contour_px_rc(
    *,
    centre_rc: tuple[float, float],
    axis_angle_rad: float,
    apex_radius_px: float,
    lam: float,
    refractive_index: float,
) -> np.ndarray:
    """The model's closed apparent contour in image ``(row, col)`` px (4 quarters mirrored,
    ``4 (MERIDIAN_NODES − 1)`` points, counter-clockwise in the axis frame from the right pole)."""
    m = meridian(lam)
    q = _apparent_zy(m, apex_radius_px, refractive_index)[::-1]  # pole -> equator
    z = np.concatenate([q[:-1, 0], -q[::-1][:-1, 0], -q[:-1, 0], q[::-1][:-1, 0]])
    y = np.concatenate([q[:-1, 1], q[::-1][:-1, 1], -q[:-1, 1], -q[::-1][:-1, 1]])
    e_z, e_y = axis_vectors(axis_angle_rad)
    return np.asarray(centre_rc, dtype=float) + z[:, None] * e_z + y[:, None] * e_y


def drop_contour_px_rc(row: Mapping[str, object], *, optics: Optics) -> np.ndarray:
    """The fitted Young–Laplace contour of a frame, closed, in image ``(row, col)`` px.

    Parameters
    ----------
    row : mapping
        A row of :func:`measure_drop_frame` (or of a drop's ``frames.csv``): its
        ``centroid_row_px``, ``centroid_col_px``, ``axis_angle_deg``, ``yl_b_um`` and
        ``yl_lambda``.
    optics : Optics
        Pixel size and refractive index (the contour is magnified by ``n`` across the axis).

    Returns
    -------
    ndarray
        ``(M, 2)`` points (apparent, as the edge points); ``(0, 2)`` when the row has no fit.
    """
    values = [
        float(row[k])  # type: ignore[arg-type]
        for k in ("centroid_row_px", "centroid_col_px", "axis_angle_deg", "yl_b_um", "yl_lambda")
    ]
    if not all(math.isfinite(v) for v in values):
        return np.empty((0, 2))
    r0, c0, angle_deg, b_um, lam = values
    return model_contour_px_rc(
        centre_rc=(r0, c0),
        axis_angle_rad=math.radians(angle_deg),
        apex_radius_px=b_um / optics.pixel_size_um,
        lam=lam,
        refractive_index=optics.refractive_index,
    )
