"""A fluorescent drop's edges refined with a first Young–Laplace fit's thickness scales."""

from __future__ import annotations

import numpy as np

from sdt_pipeline.config import Optics
from sdt_pipeline.drop.edges import fit_projection_edges
from sdt_pipeline.drop.young_laplace import (
    YoungLaplaceFit,
    fit_young_laplace,
    thickness_scale_px,
)
from sdt_pipeline.drop.young_laplace_start import start_from_points
from sdt_pipeline.image import EdgeFit, Segmentation, WallAxis
from sdt_pipeline.image.shape import symmetry_axis
from sdt_pipeline.measure.frame import MIN_EDGE_POINTS

__all__ = ["FIRST_FIT_CONVERGED_PX", "first_fit", "refine_projection", "start_angle"]

#: Convergence (px) of the first Young–Laplace fit, which only sets the second edge pass's
#: thickness scales (an edge moves ~0.2 px per unit relative change of its scale) and the last
#: fit's start: one Gauss–Newton step from the points' box, taken on the linear model when it
#: moves no residual by more than this, lands within ~5e-3 px of its minimum (edges ~1e-5 px).
FIRST_FIT_CONVERGED_PX = 0.5


def start_angle(walls: WallAxis | None, nominal: float) -> float:
    """The axis direction a shape starts from: the walls', else the nominal one."""
    wall_angle = walls.angle_rad if walls is not None else np.nan
    return wall_angle if np.isfinite(wall_angle) else nominal


def first_fit(
    edges: EdgeFit, optics: Optics, walls: WallAxis | None, nominal: float
) -> YoungLaplaceFit | None:
    """The Young–Laplace fit the shape-aware edge pass takes its thickness scales from: started
    from the points' box about their symmetry axis, to :data:`FIRST_FIT_CONVERGED_PX`."""
    pts, n = edges.boundary_px_rc, optics.refractive_index
    if pts.shape[0] < MIN_EDGE_POINTS:
        return None
    angle = symmetry_axis(pts, start_angle(walls, nominal))
    start = start_from_points(pts, refractive_index=n, axis_angle_rad=angle)
    return fit_young_laplace(pts, refractive_index=n, converged_px=FIRST_FIT_CONVERGED_PX, **start)


def refine_projection(
    image: np.ndarray,
    seg: Segmentation,
    edges: EdgeFit,
    optics: Optics,
    walls: WallAxis | None,
    nominal: float,
    ceiling: float,
) -> tuple[EdgeFit, YoungLaplaceFit | None]:
    """A fluorescent drop's edges fitted again with each profile's thickness scale from a first
    Young–Laplace fit (:mod:`sdt_pipeline.drop.edges`: a drop's caps are blunter than the
    spheroid the bead's edge model assumes), and that fit; the first edges when it fails."""
    fit = first_fit(edges, optics, walls, nominal)
    if fit is None or not fit.converged:
        return edges, None
    n = optics.refractive_index
    refined = fit_projection_edges(
        image,
        seg,
        thickness_scale=lambda pts, inward: thickness_scale_px(
            fit, pts, inward, refractive_index=n
        ),
        saturation=ceiling,
        previous=edges,  # the same profiles: from the first fit (a few iterations)
    )
    return refined, fit
