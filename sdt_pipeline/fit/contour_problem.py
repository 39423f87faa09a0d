"""The contour fit's least-squares problem and its solver (see :mod:`sdt_pipeline.fit.contour`).

The parameters are the shared ones (``ln G0``, ``beta``, ``ln R0`` and, when fitted, the
detected edge's common offset and its change with the edge's obliqueness to the pixel grid)
followed by every frame's pose change (centre row, col in px, axis angle in rad). The
residuals are the edge points' normal distances (px) from the model outline at their speed,
all frames' points at once (one array: the per-frame work is vectorised), and, with the
offsets, the common offset's prior.

The model outlines are built once per evaluation of the shared parameters (one per speed),
not per frame. The Jacobian has a block-arrow form: the shared parameters' columns are dense
(forward differences: one outline per speed and parameter; the offsets' are analytic), a
frame's pose touches only its own points (analytic:
:func:`~sdt_pipeline.fit.contour_model.pose_derivatives`). :func:`solve` is Levenberg-Marquardt
on the normal equations reduced to the shared parameters (the Schur complement of the 3 x 3
pose blocks), so its cost grows with the number of points, not with the square of the number
of frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace

import numpy as np

from sdt_pipeline.errors import FitError
from sdt_pipeline.fit.contour_model import (
    apparent_outline,
    distances_and_obliqueness,
    pose_derivatives,
)

__all__ = [
    "EDGE_OFFSET_PRIOR_PX",
    "EDGE_OFFSET_WEIGHT",
    "NS",
    "NormalEquations",
    "OutlineProblem",
    "make_problem",
    "solve",
    "start_search",
]

#: beta values of the start search.
_START_BETAS = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0)
#: alpha is kept this far inside the table's top (the fit ending there is reported).
_ALPHA_TOP = 1.0 - 1e-9
#: Forward-difference steps: ln G0, beta, ln R0 (the poses' derivatives are analytic).
_STEPS = (1e-6, 1e-6, 1e-7)
#: Shared parameters: ln G0, beta, ln R0, and when the data ask for them
#: (:func:`~sdt_pipeline.fit.contour.fit_outlines`) the detected edge's common offset (px,
#: outward) and its change from edges along the pixel grid to diagonal ones (px;
#: :func:`~sdt_pipeline.fit.contour_model.grid_obliqueness`).
NS = 5
#: 1-sigma prior of the detected edge's common outward offset (px), fitted with the shape: the
#: spread of the edge model's offset on silhouettes it does not describe (a uniformly bright
#: disk, a saturating emitter, a stained shell: 2.7-4.2 px outward; on the path-length images
#: it models, below 0.15 px). One speed's outline alone hardly tells a common offset from beta.
EDGE_OFFSET_PRIOR_PX = 2.0
#: The offset prior's weight without a calibration: a nominal point scatter (px, with its
#: correlation along the outline) over the prior, so that the prior enters with about the
#: points' own weight (its 1 sigma in the fit's chi² is then 0.4-1.9 px, not 2 px).
EDGE_OFFSET_WEIGHT = 0.5 / EDGE_OFFSET_PRIOR_PX
#: Levenberg-Marquardt: relative decrease of the cost below which it has converged (1e-9 of
#: a cost of N points is ~1e-6 in chi²: the parameters within ~1e-3 of their errors), the
#: most iterations, and the damping's start and bounds.
_FTOL, _MAX_ITER, _LAMBDA0, _LAMBDA_MAX = 1e-9, 100, 1e-3, 1e10


@dataclass(frozen=True, eq=False)
class OutlineProblem:
    """The contour fit's problem (built by :func:`make_problem`).

    Attributes
    ----------
    speeds : tuple of SpeedOutlines
    source : object
        The model (``contour``, ``alpha_max``, ``beta_max``, ...).
    pixel_size_um, refractive_index, k_kg_m_per_R0sq : float
        The optics and delta_rho (kg/m³).
    starts : ndarray, shape (F, 3)
        The frames' start poses.
    points : tuple of ndarray
        Per frame, its edge points (row, col) px.
    speed_of_frame : ndarray of int
    offsets : bool
        The edge offsets are fitted (else held at 0).
    prior_px, prior_weight : float
        The common offset's prior: its centre (px) and its residual's weight (per px).
    calibrated : tuple of float or None
        The speeds' calibrated edge offset and its error (px; None: not calibrated):
        :func:`make_problem`.
    """

    speeds: tuple
    source: object
    pixel_size_um: float
    refractive_index: float
    k_kg_m_per_R0sq: float
    starts: np.ndarray
    points: tuple[np.ndarray, ...]
    speed_of_frame: np.ndarray
    offsets: bool = True
    prior_px: float = 0.0
    prior_weight: float = EDGE_OFFSET_WEIGHT
    calibrated: tuple[float, float] | None = None

    @property
    def ns(self) -> int:
        """Shared parameters: 5 with the edge offsets, else 3."""
        return NS if self.offsets else 3

    @cached_property
    def _flat(self) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """All points in one array, each point's frame, and each speed's point indices."""
        pts = np.concatenate(self.points)
        frame = np.repeat(np.arange(len(self.points)), [len(p) for p in self.points])
        speed = self.speed_of_frame[frame]
        return pts, frame, [np.flatnonzero(speed == s) for s in range(len(self.speeds))]

    def mask(self, keep) -> np.ndarray | None:
        """The per-frame ``keep`` masks as one mask over all points (None: all)."""
        return None if keep is None else np.concatenate([np.asarray(k, bool) for k in keep])

    def alphas(self, x: np.ndarray) -> np.ndarray:
        G0, R0 = math.exp(x[0]), math.exp(x[2])
        omega = np.array([s.omega_rad_s for s in self.speeds])
        return self.k_kg_m_per_R0sq * R0**2 * omega**2 / G0

    def clipped(self, x: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """alpha per speed and beta inside the table, and whether alpha was at its top."""
        beta = float(np.clip(x[1], 0.0, self.source.beta_max))
        top = float(self.source.alpha_max(beta)) * _ALPHA_TOP
        alpha = self.alphas(x)
        return np.minimum(alpha, top), beta, alpha >= top

    def outlines(self, x: np.ndarray, n: float | None = None) -> list:
        """The model outline of every speed at the shared parameters ``x``."""
        alpha, beta, _ = self.clipped(x)
        R0_um = math.exp(x[2]) * 1e6
        return [
            apparent_outline(
                self.source.contour(float(a), beta),
                R0_um=R0_um,
                pixel_size_um=self.pixel_size_um,
                refractive_index=self.refractive_index if n is None else n,
            )
            for a in alpha
        ]

    def distances(self, outlines, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every point's normal distance (px) and obliqueness at the frames' ``poses``."""
        pts, frame, by_speed = self._flat
        r, oblique = np.empty(len(pts)), np.empty(len(pts))
        for outline, idx in zip(outlines, by_speed, strict=True):
            pose = poses[frame[idx]]
            r[idx], oblique[idx] = distances_and_obliqueness(
                outline, pts[idx], pose[:, :2], pose[:, 2]
            )
        return r, oblique

    def _poses(self, x: np.ndarray) -> np.ndarray:
        return self.starts + x[self.ns :].reshape(-1, 3)

    def point_residuals(self, outlines, x: np.ndarray, poses=None):
        """The points' residuals (the offsets taken off) and their obliqueness."""
        r, oblique = self.distances(outlines, self._poses(x) if poses is None else poses)
        if self.offsets:
            r = r - x[3] - x[4] * oblique
        return r, oblique

    def residuals(self, x: np.ndarray, *, n: float | None = None, keep=None) -> np.ndarray:
        """The residual vector (the kept points', then the offset's prior)."""
        return self._with_prior(self.point_residuals(self.outlines(x, n), x)[0], x, self.mask(keep))

    def _with_prior(self, r: np.ndarray, x: np.ndarray, mask) -> np.ndarray:
        r = r if mask is None else r[mask]
        return np.append(r, (x[3] - self.prior_px) * self.prior_weight) if self.offsets else r

    @property
    def weight(self) -> float | None:
        """The offset prior's weight (None: the offsets are not fitted)."""
        return self.prior_weight if self.offsets else None

    def jacobian_parts(self, x: np.ndarray, r0: np.ndarray, oblique: np.ndarray, outlines):
        """The points' derivatives: ``(Js, Jp)``, shape (N, ns) and (N, 3) (each point's own
        frame's pose), at ``x`` where the points' residuals are ``r0``."""
        Js = np.empty((len(r0), self.ns))
        for j, h in enumerate(_STEPS):
            xh = x.copy()
            xh[j] += h
            Js[:, j] = (self.point_residuals(self.outlines(xh), xh)[0] - r0) / h
        if self.offsets:
            Js[:, 3], Js[:, 4] = -1.0, -oblique
        pts, frame, by_speed = self._flat
        poses = self._poses(x)
        oblique_px = x[4] if self.offsets else 0.0
        Jp = np.empty((len(r0), 3))
        for outline, idx in zip(outlines, by_speed, strict=True):
            pose = poses[frame[idx]]
            Jp[idx] = pose_derivatives(outline, pts[idx], pose[:, :2], pose[:, 2], oblique_px)
        return Js, Jp


def make_problem(speeds, source, pixel_size_um, refractive_index, delta_rho_kg_m3):
    """The :class:`OutlineProblem` of the speeds' frames (offsets fitted), its offset prior
    centred on the speeds' calibrated edge offset where they have one (their mean, with their
    mean error: one camera's edge, the calibration's error common to them)."""
    points, starts, speed_of = [], [], []
    for s, speed in enumerate(speeds):
        for pts, pose in zip(speed.points_px_rc, np.asarray(speed.poses, dtype=float), strict=True):
            points.append(np.asarray(pts, dtype=float).reshape(-1, 2))
            starts.append(pose)
            speed_of.append(s)
    if not points:
        raise FitError("no steady frame with edge points to fit the outline to")
    cal = [
        (s.edge_offset_px, s.edge_offset_err_px)
        for s in speeds
        if math.isfinite(getattr(s, "edge_offset_px", math.nan))
    ]
    calibrated = tuple(float(v) for v in np.mean(cal, axis=0)) if cal else None
    return OutlineProblem(
        speeds=tuple(speeds),
        source=source,
        pixel_size_um=float(pixel_size_um),
        refractive_index=float(refractive_index),
        k_kg_m_per_R0sq=float(delta_rho_kg_m3),
        starts=np.array(starts),
        points=tuple(points),
        speed_of_frame=np.array(speed_of),
        prior_px=calibrated[0] if calibrated else 0.0,
        calibrated=calibrated,
    )


def start_search(problem: OutlineProblem, R0_m: float) -> np.ndarray:
    """The start: for each beta of a coarse list, alpha from the measured d of the speeds;
    the beta whose outlines fit the start poses best."""
    nf = len(problem.points)
    best, best_cost = None, math.inf
    omega = np.array([s.omega_rad_s for s in problem.speeds])
    d = np.array([s.aspect_ratio for s in problem.speeds])
    k = problem.k_kg_m_per_R0sq * R0_m**2
    for beta in _START_BETAS:
        if beta > problem.source.beta_max:
            continue
        d_top = problem.source.aspect_ratio(problem.source.alpha_max(beta) * 0.999, beta)
        alpha = problem.source.alpha_for_aspect_ratio(np.clip(d, 1.0 + 1e-6, d_top), beta)
        G0 = float(np.exp(np.median(np.log(k * omega**2 / np.maximum(alpha, 1e-12)))))
        x = np.concatenate(
            [[math.log(G0), beta, math.log(R0_m)], np.zeros(problem.ns - 3 + 3 * nf)]
        )
        cost = float(np.sum(problem.residuals(x) ** 2))
        if cost < best_cost:
            best, best_cost = x, cost
    return best


def _frame_sums(values: np.ndarray, frame: np.ndarray, nf: int) -> np.ndarray:
    """Per frame, the sum of ``values`` (N, ...) over its points: shape (nf, ...)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(frame, flat[:, j], minlength=nf) for j in range(flat.shape[1])])
    return out.T.reshape((nf, *values.shape[1:]))


def _blocks(Js, Jp, frame, nf, weight: float | None):
    """The normal matrix's blocks: shared ``A`` (ns, ns), shared-pose ``B`` (nf, ns, 3) and
    the frames' pose blocks ``C`` (nf, 3, 3); the offset prior's row (``weight`` on x[3];
    None: no offsets) in A."""
    A = Js.T @ Js
    if weight is not None:
        A[3, 3] += weight**2
    C = _frame_sums(Jp[:, :, None] * Jp[:, None, :], frame, nf)
    B = _frame_sums(Js[:, :, None] * Jp[:, None, :], frame, nf)
    return A, B, C


def _reduced(A, B, C, gs, gp, inverse=np.linalg.inv):
    """The shared parameters' normal equations with the poses eliminated (the Schur
    complement of the pose blocks): ``S``, the right-hand side and ``C^-1``."""
    Cinv = inverse(C)
    BC = np.einsum("fij,fjk->fik", B, Cinv)
    S = A - np.einsum("fik,fjk->ij", BC, B)
    return S, gs - np.einsum("fik,fk->i", BC, gp), Cinv


@dataclass(frozen=True, eq=False)
class NormalEquations:
    """``J^T J`` of the problem at a point, reduced to the shared parameters.

    Attributes
    ----------
    Js, Jp : ndarray
        The kept points' derivatives by the shared parameters and by their frame's pose.
    frame : ndarray of int
        Each kept point's frame.
    nf : int
    weight : float or None
        The offset prior's weight when the edge offsets are fitted (the residuals then end
        with the prior's), else None.
    """

    Js: np.ndarray
    Jp: np.ndarray
    frame: np.ndarray
    nf: int
    weight: float | None

    @cached_property
    def _parts(self):
        A, B, C = _blocks(self.Js, self.Jp, self.frame, self.nf, self.weight)
        no = np.zeros((self.nf, 3))
        S, _, Cinv = _reduced(A, B, C, np.zeros(len(A)), no, inverse=np.linalg.pinv)
        return B, Cinv, np.linalg.pinv(S)

    @property
    def shared_inverse(self) -> np.ndarray:
        """The shared parameters' block of ``(J^T J)^-1`` (ns, ns)."""
        return self._parts[2]

    @property
    def n_parameters(self) -> int:
        """All the fitted parameters: the shared ones and 3 per frame."""
        return self.Js.shape[1] + 3 * self.nf

    def shift(self, dr: np.ndarray) -> np.ndarray:
        """The refitted change of the shared parameters when the residuals change by ``dr``
        (the points', then the prior's when fitted): ``-((J^T J)^-1 J^T dr)`` shared part."""
        B, Cinv, Sinv = self._parts
        npt = len(self.Js)
        gs = self.Js.T @ dr[:npt]
        if self.weight is not None and len(dr) > npt:
            gs[3] += self.weight * dr[npt]
        gp = _frame_sums(self.Jp * dr[:npt, None], self.frame, self.nf)
        return -(Sinv @ (gs - np.einsum("fik,fkj,fj->i", B, Cinv, gp)))


def _step(Js, Jp, r, frame, nf, prior, lam) -> tuple[np.ndarray, np.ndarray, float]:
    """The damped Gauss-Newton step (shared, poses) through the Schur complement of the
    pose blocks (Marquardt's scaling: the normal matrix's diagonal), and the decrease of
    the cost it predicts; ``prior``: the offset prior's ``(residual, weight)`` or None."""
    A, B, C = _blocks(Js, Jp, frame, nf, None if prior is None else prior[1])
    gs, gp = Js.T @ r, _frame_sums(Jp * r[:, None], frame, nf)
    if prior is not None:  # the offset prior's residual
        gs[3] += prior[1] * prior[0]
    # a parameter held at a bound by the residuals' clipping (beta, alpha at the table's
    # top) has no derivative there: it is not stepped
    dead = np.diag(A) <= 1e-14 * max(float(np.max(np.diag(A))), 1e-300)
    A[dead, :], A[:, dead], gs[dead] = 0.0, 0.0, 0.0
    B[:, dead, :] = 0.0
    dA = np.where(dead, 1.0, np.diag(A))
    dC = np.maximum(np.einsum("fii->fi", C), 1e-12)
    A = A + np.diag(np.where(dead, 1.0, lam * dA))
    C = C + lam * dC[:, :, None] * np.eye(3)
    S, rhs, Cinv = _reduced(A, B, C, gs, gp)
    ds = -np.linalg.lstsq(S, rhs, rcond=None)[0]
    dp = -np.einsum("fij,fj->fi", Cinv, gp + np.einsum("fki,k->fi", B, ds))
    return ds, dp, -float(gs @ ds + np.sum(gp * dp))  # the cost's predicted decrease


def solve(problem: OutlineProblem, x0: np.ndarray, keep=None) -> SimpleNamespace:
    """Levenberg-Marquardt from ``x0`` over the kept points (beta's bounds are kept by the
    residuals' clipping, and an optimum on one is reported as such). Returns ``x``, ``fun``
    (the residuals), ``normal`` (:class:`NormalEquations` at ``x``), ``success``, ``status``
    (0: the iterations ran out) and ``message``, as :func:`scipy.optimize.least_squares`."""
    x = np.asarray(x0, dtype=float).copy()
    x[1] = float(np.clip(x[1], 0.0, problem.source.beta_max))
    mask = problem.mask(keep)
    frame = problem._flat[1] if mask is None else problem._flat[1][mask]
    nf, ns = len(problem.points), problem.ns
    pick = slice(None) if mask is None else mask

    def evaluate(x):
        outlines = problem.outlines(x)
        r, oblique = problem.point_residuals(outlines, x)
        full = problem._with_prior(r, x, mask)
        return outlines, r, oblique, full, float(full @ full)

    outlines, r, oblique, full, cost = evaluate(x)
    lam, status, message = _LAMBDA0, 0, "the iterations ran out"
    Js, Jp = problem.jacobian_parts(x, r, oblique, outlines)
    for _ in range(_MAX_ITER):
        prior = (full[-1], problem.prior_weight) if problem.offsets else None
        moved = False
        while lam <= _LAMBDA_MAX:
            ds, dp, predicted = _step(Js[pick], Jp[pick], r[pick], frame, nf, prior, lam)
            xn = x.copy()
            xn[:ns] += ds
            xn[ns:] += dp.ravel()
            xn[1] = float(np.clip(xn[1], 0.0, problem.source.beta_max))
            trial = evaluate(xn)
            if trial[-1] < cost:
                if cost - trial[-1] <= _FTOL * cost:
                    status, message = 1, "the cost's relative decrease is below ftol"
                x, (outlines, r, oblique, full, cost), moved = xn, trial, True
                lam = max(lam / 3.0, 1e-12)
                break
            if predicted <= _FTOL * cost:  # the step left is below round-off: converged
                status, message = 2, "the predicted decrease is below ftol"
                break
            lam *= 10.0
        else:  # no step lowers the cost: at the optimum to round-off
            status, message = 2, "no step lowers the cost"
        if moved:
            Js, Jp = problem.jacobian_parts(x, r, oblique, outlines)
        if status:
            break
    normal = NormalEquations(Js[pick], Jp[pick], frame, nf, problem.weight)
    return SimpleNamespace(
        x=x, fun=full, normal=normal, success=status > 0, status=status, message=message
    )
