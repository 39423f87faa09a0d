"""The whole-contour fit: alpha, beta and R0 from the sub-pixel outlines of steady frames.

Every edge point of every steady frame (the points :func:`sdt_pipeline.measure.frame_edges`
gives, the ones the d measurement fits) is compared with the model's outline at the frame's
speed, ``alpha_s = delta_rho R0² omega_s² / G0`` and a common ``beta`` (and the law's fixed
parameters): the residual is the point's distance from the outline along its normal, in pixels
(:mod:`~sdt_pipeline.fit.contour_model`). Fitted by least squares: ``ln G0``, ``beta`` and
``ln R0`` shared by all frames (the bead keeps its volume), and each frame's pose (centre and
axis angle) free. One speed is enough: the outline's shape at one ``alpha`` fixes ``beta``
(capillary-dominated beads are drop-like, elastic-dominated ones spindle-like at equal d).

Errors (:class:`OutlineFit`): the statistical covariance from the Jacobian with the residual
scatter, inflated by the correlation of neighbouring edge points (``tau``); and the
sensitivities of the three shared parameters to the systematic sources the scatter does not
show: a common outward offset of the detected edge (``edge_sys_px``: blur, projection model,
pixel-locking; :data:`EDGE_SYS_PX`), the refractive index (across-axis scale) and the pixel size
(which only moves R0). The model outline comes from the model table (its contour interpolation's
accuracy: :data:`TABLE_CONTOUR_ERROR_R0`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from sdt_pipeline.errors import FitError
from sdt_pipeline.fit.contour_problem import (
    EDGE_OFFSET_PRIOR_PX,
    NS,
    OutlineProblem,
    make_problem,
    solve,
    start_search,
)
from sdt_pipeline.fit.contour_residuals import (
    EDGE_PATTERNS,
    misfit_profile,
    refit_shift,
    residual_tau,
    varying_edge_shifts,
)

__all__ = [
    "EDGE_OFFSET_MAX_PX",
    "EDGE_SYS_PX",
    "MISFIT_SYS_PER_PX",
    "MISFIT_WARN_PX",
    "TABLE_CONTOUR_ERROR_R0",
    "OutlineFit",
    "SpeedOutlines",
    "fit_outlines",
]

#: 1-sigma systematic offset (px) of the detected edge along its normal, common to all points:
#: the largest bias of the edge model seen on renders of several optical models (PSF 1-6 µm,
#: 8/16-bit, MJPG, no supersampling), see tests/test_contour_fit.py and docs/contour.md.
EDGE_SYS_PX = 0.15
#: The outline's shape misfit (:attr:`OutlineFit.misfit_px`) above this is a warning.
MISFIT_WARN_PX = 0.04
#: Relative systematic error of G0 and Gamma (and beta) per px of shape misfit: calibrated on
#: renders whose edges the edge model does not describe (a step silhouette, a bright rim, a
#: defocus disk, a gamma response: G0 off by 1-10 % at misfits of 0.03-0.35 px,
#: tests/test_contour_fit.py); renders it describes have misfits <= 0.02 px.
MISFIT_SYS_PER_PX = 0.15
#: Accuracy of the table's interpolated contours (R0 units; the largest normal distance from direct
#: DOLFINx contours at off-grid points on the same mesh; tests/test_contour_fit.py).
TABLE_CONTOUR_ERROR_R0 = 1e-4
#: Points farther than this many robust sigmas from the first fit's outline are left out.
OUTLIER_SIGMAS = 5.0
#: The edge offsets are kept free when their fit lowers the AIC (chi² on the free fit's
#: scatter, tau included, + 2 per parameter) by this much; else they are held at 0 (the edge
#: model describes the edge: its common offset then enters as the ``edge`` systematic at
#: ``edge_sys_px``). Gains seen: 1168 on a silhouette (H1 of tools/contour_hidden.py, mostly
#: the obliqueness term), 3.8 on sdt-synth's setting gel, whose changing shape (misfit 0.09
#: px) a free common offset absorbs at 10 px "3.5 sigma": an offset beyond its error alone is
#: not the data asking for it.
OFFSET_AIC_GAIN = 10.0
#: The most (px) a freed edge offset (common or oblique) can be and still be an edge's error:
#: 3 sigma of the offset's prior (silhouettes the edge model does not describe: 2.7-4.2 px).
#: A fit that wants more is a shape the model does not describe (sdt-synth's setting gel over
#: its whole recording: 29 px "gained" 14 in AIC, trading the offset against beta); its
#: offsets are then held at 0 and :attr:`OutlineFit.edge_offsets_refused` says so.
EDGE_OFFSET_MAX_PX = 3 * EDGE_OFFSET_PRIOR_PX


@dataclass(frozen=True, eq=False)
class SpeedOutlines:
    """The edge points of the steady frames of one speed.

    Attributes
    ----------
    label : str
        Names the speed in messages (the recording).
    omega_rad_s : float
    points_px_rc : tuple of ndarray
        Per frame, ``(N, 2)`` edge points (row, col) px, apparent across the axis.
    poses : ndarray, shape (F, 3)
        Per frame, the start pose: centre row, centre col (px) and axis angle (rad).
    aspect_ratio : float
        The measured (true) d of the speed: the start of alpha.
    edge_offset_px, edge_offset_err_px : float
        How far the edge model puts the points outside the boundary on this recording's
        optics, calibrated on its edge profiles (:mod:`sdt_pipeline.image.edge_offset`), and
        its error (px); nan: not calibrated. The common offset's prior is centred there with
        that error (uncalibrated: 0 with :data:`EDGE_OFFSET_PRIOR_PX`).
    """

    label: str
    omega_rad_s: float
    points_px_rc: tuple[np.ndarray, ...]
    poses: np.ndarray
    aspect_ratio: float
    edge_offset_px: float = math.nan
    edge_offset_err_px: float = math.nan


@dataclass(frozen=True, eq=False)
class OutlineFit:
    """The optimum of :func:`fit_outlines`.

    Attributes
    ----------
    G0_Pa, beta, R0_m : float
    alpha : ndarray
        Per speed, at the optimum.
    x : ndarray
        The shared parameters ``(ln G0, beta, ln R0)`` at the optimum (a start for another
        fit).
    cov : ndarray, shape (3, 3)
        Statistical covariance of ``(ln G0, beta, ln R0)`` (scatter and tau included).
    sys : dict of str to ndarray
        1-sigma shifts of ``(ln G0, beta, ln R0)`` per systematic source (``edge``,
        ``refractive_index``); independent of each other.
    rms_px, tau : float
        Residual scatter (px, per degree of freedom) and its inflation by correlated
        neighbours (variance factor).
    rss_px2 : float
        Sum of the squared residuals (px²).
    n_points, n_frames, n_outliers : int
    at_table_top, at_beta_max : bool
        The optimum is at the table's largest alpha (d) or beta: outside its range.
    residual_rms_px : ndarray
        Per speed, the residual scatter.
    poses : ndarray, shape (F, 3)
        Fitted pose of every frame.
    misfit_px : ndarray
        Per speed, the rms over polar-angle bins
        (:data:`~sdt_pipeline.fit.contour_residuals.N_MISFIT_BINS`) of the residual averaged
        over the frames and the bin, less what the points' scatter alone gives it
        (in quadrature): the outline's shape the model misses (the edge's noise averages out
        over the frames, a wrong shape or an edge offset varying around the outline does not).
    edge_offsets_fitted : bool
        Whether the edge offsets were fitted (the data asked for them) or held at 0.
    edge_offset_px, edge_offset_err_px : ndarray, shape (2,)
        The fit with the offsets free: the common offset and its change with obliqueness (px),
        and their errors (scatter and tau, and their shifts by an edge offset varying around
        the outline at the shape misfit), whichever fit was kept.
    edge_offset_aic_gain : float
        How much freeing the offsets lowered the AIC (nan when not compared).
    edge_offsets_refused : bool
        The AIC asked for the offsets but the free fit's exceed :data:`EDGE_OFFSET_MAX_PX`, or
        the free fit did not converge (its offsets then nan): held at 0, the outline's shape
        is not one the model describes (a changing shape).
    edge_offset_calibrated : tuple of float or None
        The common offset's prior from the edge profiles (:attr:`SpeedOutlines.edge_offset_px`
        and its error), None when not calibrated.
    """

    G0_Pa: float
    beta: float
    R0_m: float
    alpha: np.ndarray
    x: np.ndarray
    cov: np.ndarray
    sys: dict
    rms_px: float
    tau: float
    rss_px2: float
    n_points: int
    n_frames: int
    n_outliers: int
    at_table_top: bool
    at_beta_max: bool
    residual_rms_px: np.ndarray
    poses: np.ndarray
    misfit_px: np.ndarray
    edge_offsets_fitted: bool
    edge_offset_px: np.ndarray
    edge_offset_err_px: np.ndarray
    edge_offset_aic_gain: float
    edge_offsets_refused: bool = False
    edge_offset_calibrated: tuple[float, float] | None = None


def fit_outlines(
    speeds: Sequence[SpeedOutlines],
    *,
    source,
    pixel_size_um: float,
    refractive_index: float,
    refractive_index_err: float = 0.0,
    R0_m: float,
    delta_rho_kg_m3: float,
    edge_sys_px: float = EDGE_SYS_PX,
    start: Sequence[float] | OutlineFit | None = None,
    edge_offsets: bool | None = None,
) -> OutlineFit:
    """Fit ``G0``, ``beta`` and ``R0`` (and each frame's pose) to the outlines of all speeds.

    Parameters
    ----------
    speeds : sequence of SpeedOutlines
    source : object
        The model in solver units with ``contour(alpha, beta)``, ``aspect_ratio``,
        ``alpha_for_aspect_ratio``, ``alpha_max(beta)``, ``beta_max`` (a
        :class:`solver.ModelTable` or a law table's slice).
    pixel_size_um, refractive_index, refractive_index_err : float
        The optics (``n`` divides the across-axis coordinates; its error is propagated).
    R0_m : float
        The start of R0 (the volume-equivalent or the configured radius).
    delta_rho_kg_m3 : float
    edge_sys_px : float
        1-sigma common offset of the detected edge (px), propagated.
    start : (float, float, float) or OutlineFit, optional
        ``(ln G0, beta, ln R0)`` to start from instead of the start search (a neighbouring
        fit's optimum), or a fit of the same frames (another law's, or at a neighbouring law
        parameter): its edge offsets are the start too, and its poses for the same number of
        frames. With a start and ``edge_offsets`` True only the fit with the offsets free is
        made (its :attr:`~OutlineFit.edge_offset_aic_gain` then nan).
    edge_offsets : bool, optional
        Fit the edge's common offset and its change with obliqueness (True), hold them at 0
        (False), or (None) fit both ways and keep them free only when the data ask for them:
        an AIC gain above :data:`OFFSET_AIC_GAIN` (optics the edge model does not describe)
        and offsets within :data:`EDGE_OFFSET_MAX_PX` (beyond it, or a free fit that does not
        converge: held, ``edge_offsets_refused``).

    Raises
    ------
    FitError
        No frame, or the optimiser failed.
    """
    problem = make_problem(speeds, source, pixel_size_um, refractive_index, delta_rho_kg_m3)
    held = replace(problem, offsets=False)
    poses, offsets = np.zeros(3 * len(held.points)), np.zeros(NS - 3)
    if isinstance(start, OutlineFit):
        offsets = start.edge_offset_px if start.edge_offsets_fitted else offsets
        if start.n_frames == len(held.points):  # its poses too: the same frames
            poses = (start.poses - held.starts).ravel()
    if edge_offsets is True and start is not None:  # one fit, from the start
        x = np.concatenate([np.asarray(getattr(start, "x", start), float)[:3], offsets, poses])
        problem = _weighted(problem, start if isinstance(start, OutlineFit) else None)
        return _fit(problem, x, refractive_index_err, edge_sys_px)
    if start is None:
        x0 = start_search(held, R0_m)
    else:
        x0 = np.concatenate([np.asarray(getattr(start, "x", start), dtype=float)[:3], poses])
    fixed = _fit(held, x0, refractive_index_err, edge_sys_px)
    if edge_offsets is False:
        return fixed
    problem = _weighted(problem, fixed)
    x1 = np.concatenate([fixed.x, [problem.prior_px, 0.0], (fixed.poses - held.starts).ravel()])
    try:
        free = _fit(problem, x1, refractive_index_err, edge_sys_px)
    except FitError:  # the offsets run away (a setting gel's whole recording): held
        nan = np.full(2, math.nan)
        return replace(fixed, edge_offset_px=nan, edge_offset_err_px=nan, edge_offsets_refused=True)
    gain = (fixed.rss_px2 - free.rss_px2) / (free.rms_px**2 * free.tau) - 2.0 * (NS - 3)
    plausible = bool(np.all(np.abs(free.edge_offset_px) <= EDGE_OFFSET_MAX_PX))
    keep_free = edge_offsets is True or (gain > OFFSET_AIC_GAIN and plausible)
    chosen = free if keep_free else fixed
    return replace(
        chosen,
        edge_offset_px=free.edge_offset_px,
        edge_offset_err_px=free.edge_offset_err_px,
        edge_offset_aic_gain=float(gain),
        edge_offsets_refused=not keep_free and gain > OFFSET_AIC_GAIN,
    )


#: The points' scatter (px, with tau) a calibrated prior's weight assumes when no fit of
#: the same points has measured it.
NOMINAL_SCATTER_PX = 0.5


def _weighted(problem: OutlineProblem, fit: OutlineFit | None) -> OutlineProblem:
    """``problem`` with a calibrated offset prior weighted at its stated error: its residual's
    weight is the points' scatter (``fit``'s, tau included) over that error, so that in the
    fit's chi² (scaled by that scatter) the prior's 1 sigma is the calibration's."""
    if problem.calibrated is None:
        return problem
    scatter = NOMINAL_SCATTER_PX if fit is None else fit.rms_px * math.sqrt(fit.tau)
    return replace(problem, prior_weight=scatter / max(problem.calibrated[1], 1e-3))


def _fit(problem: OutlineProblem, x0, refractive_index_err, edge_sys_px) -> OutlineFit:
    """The fit from ``x0``, again without the points beyond :data:`OUTLIER_SIGMAS`."""
    first = solve(problem, x0)
    r = first.fun
    sigma = 1.4826 * np.median(np.abs(r - np.median(r)))
    keep, start = [], 0
    for pts in problem.points:
        keep.append(np.abs(r[start : start + len(pts)]) <= OUTLIER_SIGMAS * max(sigma, 1e-6))
        start += len(pts)
    # the fit again without the outliers (when there are any)
    sol = solve(problem, first.x, keep) if not all(k.all() for k in keep) else first
    if not sol.success and sol.status <= 0:
        raise FitError(f"the contour fit did not converge ({sol.message})")
    return _optimum(problem, sol, keep, refractive_index_err, edge_sys_px)


def _optimum(problem: OutlineProblem, sol, keep, refractive_index_err, edge_sys_px) -> OutlineFit:
    normal = sol.normal
    ns = problem.ns
    r = sol.fun[:-1] if problem.offsets else sol.fun  # the last: the offset's prior
    dof = max(len(r) - normal.n_parameters, 1)
    s2 = float(np.sum(r**2)) / dof
    sizes = [int(np.count_nonzero(k)) for k in keep]
    tau = residual_tau(r, sizes)
    cov = normal.shared_inverse[:3, :3] * s2 * tau
    poses = problem.starts + sol.x[ns:].reshape(-1, 3)
    misfit = misfit_profile(problem, poses, keep, r, sizes)
    if problem.offsets:
        sys = varying_edge_shifts(problem, poses, keep, normal, max(edge_sys_px, *misfit))
        offset = np.asarray(sol.x[3:NS], dtype=float)
        # the offsets' errors: scatter and tau, and what the shape misfit moves them by
        shape = varying_edge_shifts(problem, poses, keep, normal, float(np.nanmax(misfit)), NS)
        moved = sum(v[3:NS] ** 2 for v in shape.values())
        offset_err = np.sqrt(np.diag(normal.shared_inverse)[3:NS] * s2 * tau + moved)
    else:  # a common offset of edge_sys_px, and the outline's varying part at its misfit
        common = {"edge": refit_shift(normal, np.full(len(r), -edge_sys_px))}
        amplitude = float(np.nanmax([*misfit, 0.0]))
        varying = varying_edge_shifts(problem, poses, keep, normal, amplitude).values()
        sys = {**common, **{f"edge_cos{k}": v for k, v in zip(EDGE_PATTERNS, varying, strict=True)}}
        offset, offset_err = np.zeros(2), np.full(2, np.nan)
    if refractive_index_err > 0:
        h = 1e-4 * problem.refractive_index
        dr = (problem.residuals(sol.x, n=problem.refractive_index + h, keep=keep) - sol.fun) / h
        sys["refractive_index"] = refit_shift(normal, dr * refractive_index_err)
    alpha_raw = problem.alphas(sol.x)
    _, beta, at_top = problem.clipped(sol.x)
    per_speed, start = [], 0
    speed_rows = [[] for _ in problem.speeds]
    for i, size in enumerate(sizes):
        speed_rows[problem.speed_of_frame[i]].append(r[start : start + size])
        start += size
    per_speed = np.array([np.sqrt(np.mean(np.concatenate(c) ** 2)) for c in speed_rows])
    return OutlineFit(
        G0_Pa=math.exp(sol.x[0]),
        beta=beta,
        R0_m=math.exp(sol.x[2]),
        alpha=np.asarray(alpha_raw),
        x=np.asarray(sol.x[:3], dtype=float),
        cov=cov,
        sys=sys,
        rms_px=math.sqrt(s2),
        tau=tau,
        rss_px2=float(np.sum(r**2)),
        n_points=len(r),
        n_frames=len(problem.points),
        n_outliers=int(sum(len(p) for p in problem.points) - len(r)),
        at_table_top=bool(np.any(at_top)),
        at_beta_max=bool(beta >= problem.source.beta_max * (1 - 1e-6)),
        residual_rms_px=per_speed,
        poses=poses,
        misfit_px=misfit,
        edge_offsets_fitted=problem.offsets,
        edge_offset_px=offset,
        edge_offset_err_px=offset_err,
        edge_offset_aic_gain=math.nan,
        edge_offset_calibrated=problem.calibrated,
    )
