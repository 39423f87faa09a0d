"""A fluorescent drop's edge points with each profile's thickness scale from its fitted shape.

The projection edge model of :mod:`sdt_pipeline.image.edges` fits, on each profile, the
blurred path length ``t(u) ∝ sqrt(u (2ρ − u))`` (``u``: inward distance from the edge) to
second order in ``u / ρ``. It takes ``ρ`` as half the object's chord along the profile: exact for
a spheroid, but a drop's caps are blunter than a spheroid's of the same length (a pole's
``t(u)`` curves on the scale of the apex radius ``b``, not of ``L/2``), which biases the cap
points outward by ~0.15 px on a drop ~170 px long. Given the drop's shape (e.g. a first
Young–Laplace fit), :func:`fit_projection_edges` fits the same model on the same profiles with
``ρ = −F′/F″`` at the edge, ``F(u) = r(z)² − y²`` the squared half path length along the profile
(its local quadratic over the fitted window).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sdt_pipeline.image.edges import (
    EDGE_MARGIN_PX,
    PROFILE_IN_MAX_PX,
    PROFILE_IN_MIN_PX,
    PROFILE_OUT_PX,
    RECENTRE_PASSES,
    RESIDUAL_REJECT_FACTOR,
    EdgeFit,
    sample_and_fit,
)
from sdt_pipeline.image.profiles import profile_lines
from sdt_pipeline.image.segment import Segmentation

__all__ = ["RHO_MAX_PX", "fit_projection_edges"]

#: Largest thickness scale (px): a profile nearly tangent to the outline sees a flat thickness.
RHO_MAX_PX = 1e4


def fit_projection_edges(
    image: np.ndarray,
    seg: Segmentation,
    *,
    thickness_scale: Callable[[np.ndarray, np.ndarray], np.ndarray],
    saturation: float | None = None,
    previous: EdgeFit | None = None,
) -> EdgeFit:
    """:func:`~sdt_pipeline.image.fit_edges` with each profile's ``ρ`` from a shape model.

    Parameters
    ----------
    image : ndarray
        The full-resolution 2-D ``(row, col)`` frame.
    seg : Segmentation
        The object (:func:`~sdt_pipeline.image.segment_bead`): the profiles are placed on its
        coarse outline exactly as :func:`~sdt_pipeline.image.fit_edges` places them.
    thickness_scale : callable, keyword-only
        ``thickness_scale(points_rc, inward_rc) -> rho_px``: for profiles through the points
        (``(N, 2)`` image px) running inward along the unit vectors ``inward_rc``, the scale
        ``ρ`` (px along the profile) of the path length's curvature at the edge (NaN or
        non-positive: the chord's half, as for beads).
    saturation : float, keyword-only, optional
        Sensor ceiling; samples at or above it are left out of the fits.
    previous : EdgeFit, keyword-only, optional
        A fit of the same profiles (:func:`~sdt_pipeline.image.fit_edges` on the same
        segmentation): its re-centred profiles and their parameters are where this fit starts
        (a few iterations instead of ten).

    Returns
    -------
    EdgeFit
    """
    normal, base, direction, _ = profile_lines(seg)
    init = None
    first = previous.profiles.start(direction) if previous and previous.profiles else None
    if first is not None:
        base, init = first
    rho = np.asarray(thickness_scale(base.astype(float), -direction.astype(float)), dtype=float)
    rho = np.where(np.isfinite(rho) & (rho > 0), rho, RHO_MAX_PX)
    rho = np.clip(rho, 2.0 * PROFILE_IN_MIN_PX, RHO_MAX_PX)
    w_in = np.clip(rho / 2.0, PROFILE_IN_MIN_PX, PROFILE_IN_MAX_PX)
    e, sigma, resid, ok, start, n_sat, n_valid = sample_and_fit(
        image, base, direction, rho, w_in, saturation, init
    )
    for _ in range(RECENTRE_PASSES):
        redo = ~ok | (e > PROFILE_OUT_PX - EDGE_MARGIN_PX) | (e < -w_in + EDGE_MARGIN_PX)
        if not redo.any():
            break
        shift = np.rint(np.where(ok, e, start)[redo]).astype(int)
        base2 = base[redo] + direction[redo] * shift[:, None]
        e2, s2, r2, ok2, st2, _, _ = sample_and_fit(
            image, base2, direction[redo], rho[redo], w_in[redo], saturation
        )
        idx = np.nonzero(redo)[0]
        base[idx], e[idx], sigma[idx], resid[idx], ok[idx], start[idx] = base2, e2, s2, r2, ok2, st2
    if ok.any():
        ok &= resid <= RESIDUAL_REJECT_FACTOR * np.median(resid[ok])
    boundary = base + direction * e[:, None]
    return EdgeFit(
        boundary_px_rc=boundary[ok],
        normal_rc=normal[ok],
        sigma_px=sigma[ok],
        residual=resid[ok],
        saturated_fraction=n_sat / max(n_valid, 1),
        n_rejected=int((~ok).sum()),
    )
