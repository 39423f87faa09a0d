"""Quarter-disk meridian mesh of the bead with a quadratic (isoparametric) curved boundary.

The meridian half-plane uses coordinates ``(r, z)``: ``r`` is the distance from the spin axis,
``z`` runs along it. The reference bead is the quarter disk ``r >= 0, z >= 0, r**2 + z**2 <= 1``
(R0 = 1). This module is numpy/scipy only; :mod:`solver.fem` turns its arrays into a DOLFINx
mesh.

Construction: nodes on concentric quarter circles of radius ``k / n`` (``k = 0..n``), each
circle divided into arcs of length about ``1 / n``, Delaunay-triangulated; then each triangle
gets its three edge mid-nodes, those of edges on the curved boundary moved onto the circle, so
that the quadratic geometry follows the true boundary to O(h**4) in position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

#: Named mesh resolutions: number of radial divisions of the unit radius. "default" was chosen by
#: the mesh-convergence study in ``benchmarks/bench_solver.py`` (see the report there).
MESH_DIVISIONS: dict[str, int] = {"coarse": 8, "default": 32, "fine": 64}

#: Boundary tags of the meridian domain (facet markers).
TAG_AXIS = 1  # r = 0: u_r = 0
TAG_EQUATOR = 2  # z = 0: u_z = 0 (mirror symmetry)
TAG_SURFACE = 3  # r**2 + z**2 = 1: the bead's free, curved boundary

# Geometric tolerance for classifying nodes onto the axis, equator or circle (coordinates are
# built exactly, so only round-off needs absorbing).
_GEOM_TOL = 1e-10


@dataclass(frozen=True)
class MeshArrays:
    """A quadratic triangle mesh of the quarter disk.

    Attributes
    ----------
    x : ndarray, shape (n_nodes, 2)
        Node coordinates ``(r, z)``.
    cells : ndarray, shape (n_cells, 6), int64
        Nodes of each triangle in DOLFINx order: vertices 0, 1, 2, then the mid-nodes of the
        edges (1, 2), (0, 2), (0, 1).
    divisions : int
        Number of radial divisions (the element size is about ``1 / divisions``).
    """

    x: np.ndarray
    cells: np.ndarray
    divisions: int


def mesh_divisions(mesh: str | int) -> int:
    """Number of radial divisions for a named mesh (``"coarse"|"default"|"fine"``) or an int."""
    if isinstance(mesh, bool):
        raise ValueError(f"mesh must be one of {sorted(MESH_DIVISIONS)} or an int >= 2")
    if isinstance(mesh, int | np.integer):
        if mesh < 2:
            raise ValueError(f"mesh divisions must be >= 2, got {mesh}")
        return int(mesh)
    try:
        return MESH_DIVISIONS[mesh]
    except KeyError:
        raise ValueError(
            f"unknown mesh {mesh!r}: expected one of {sorted(MESH_DIVISIONS)} or an int >= 2"
        ) from None


def quarter_disk(divisions: int) -> MeshArrays:
    """Build the quadratic quarter-disk mesh with ``divisions`` radial divisions.

    Parameters
    ----------
    divisions : int
        Number of concentric rings (>= 2); element size about ``1 / divisions``.

    Returns
    -------
    MeshArrays
        Nodes ``(r, z)`` and 6-node cells (DOLFINx ordering).
    """
    n = int(divisions)
    if n < 2:
        raise ValueError(f"divisions must be >= 2, got {divisions}")
    pts = [np.zeros((1, 2))]
    for k in range(1, n + 1):
        rho = k / n
        n_arc = max(1, round(k * np.pi / 2))
        th = np.linspace(0.0, np.pi / 2, n_arc + 1)
        ring = np.column_stack([rho * np.sin(th), rho * np.cos(th)])
        ring[0, 0] = 0.0  # exactly on the axis
        ring[-1, 1] = 0.0  # exactly on the equator
        pts.append(ring)
    xv = np.vstack(pts)
    tri = Delaunay(xv).simplices.astype(np.int64)
    area = 0.5 * _signed_area2(xv, tri)
    # Co-circular nodes can yield (near-)flat triangles on the hull: drop them; flip the
    # orientation of the rest to counter-clockwise.
    keep = np.abs(area) > 1e-12 / n**2
    tri, area = tri[keep], area[keep]
    tri[area < 0] = tri[area < 0][:, [0, 2, 1]]
    if np.unique(tri).size != xv.shape[0]:
        raise RuntimeError("quarter-disk triangulation lost nodes")

    on_circle = np.abs(np.hypot(xv[:, 0], xv[:, 1]) - 1.0) < _GEOM_TOL
    edges = np.concatenate([tri[:, [1, 2]], tri[:, [0, 2]], tri[:, [0, 1]]])
    edges.sort(axis=1)
    uniq, inverse, count = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    mid = 0.5 * (xv[uniq[:, 0]] + xv[uniq[:, 1]])
    curved = (count == 1) & on_circle[uniq[:, 0]] & on_circle[uniq[:, 1]]
    th0 = np.arctan2(xv[uniq[curved, 0], 0], xv[uniq[curved, 0], 1])
    th1 = np.arctan2(xv[uniq[curved, 1], 0], xv[uniq[curved, 1], 1])
    thm = 0.5 * (th0 + th1)
    mid[curved] = np.column_stack([np.sin(thm), np.cos(thm)])
    mid[np.abs(mid[:, 0]) < _GEOM_TOL, 0] = 0.0
    mid[np.abs(mid[:, 1]) < _GEOM_TOL, 1] = 0.0
    nt = tri.shape[0]
    edge_ids = inverse.reshape(3, nt).T + xv.shape[0]
    cells = np.hstack([tri, edge_ids]).astype(np.int64)
    x = np.vstack([xv, mid])
    return MeshArrays(x=x, cells=cells, divisions=n)


def _signed_area2(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
