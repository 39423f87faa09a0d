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
MESH_DIVISIONS: dict[str, tuple[int, int]] = {
    "coarse": (8, 8),
    "default": (16, 80),
    "fine": (32, 160),
}
#: Growth rate of the element size away from the surface on graded meshes (the size grows by
#: this fraction of the distance to the surface). The spurious modes at large beta * alpha
#: live in a surface layer a few elements deep: a slow growth keeps that layer fine (0.5 was
#: not enough, 0.1 is; see benchmarks/bench_solver.py).
GRADING = 0.1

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
    divisions : tuple of int
        ``(core, surface)`` divisions (element sizes about ``1/core`` and ``1/surface``).
    """

    x: np.ndarray
    cells: np.ndarray
    divisions: tuple[int, int]


def mesh_divisions(mesh: str | int | tuple[int, int]) -> tuple[int, int]:
    """``(core, surface)`` divisions of a named mesh, an int (uniform) or a pair.

    Parameters
    ----------
    mesh : {"coarse", "default", "fine"}, int or (int, int)
        A name of :data:`MESH_DIVISIONS`, ``n`` (uniform size ``1/n``) or ``(n, m)``: size
        ``1/n`` in the core graded to ``1/m`` at the curved surface (``m >= n >= 2``).
    """
    if isinstance(mesh, str):
        try:
            return MESH_DIVISIONS[mesh]
        except KeyError:
            raise ValueError(
                f"unknown mesh {mesh!r}: expected one of {sorted(MESH_DIVISIONS)}, an int or "
                "a pair (core, surface) of divisions"
            ) from None
    if isinstance(mesh, int | np.integer) and not isinstance(mesh, bool):
        pair = (int(mesh), int(mesh))
    elif isinstance(mesh, tuple | list) and len(mesh) == 2:
        pair = (int(mesh[0]), int(mesh[1]))
    else:
        raise ValueError(f"mesh must be a name of {sorted(MESH_DIVISIONS)}, an int or a pair")
    if pair[0] < 2 or pair[1] < pair[0]:
        raise ValueError(f"mesh divisions need surface >= core >= 2, got {pair}")
    return pair


def ring_radii(divisions: int, surface_divisions: int | None = None) -> np.ndarray:
    """Radii of the node rings, from the centre (0) to the surface (1).

    Element size ``h(rho) = min(1/n, 1/m + GRADING * (1 - rho))``: ``1/m`` at the surface,
    growing linearly inwards up to ``1/n``.
    """
    n = int(divisions)
    m = n if surface_divisions is None else int(surface_divisions)
    if m == n:
        return np.arange(n + 1) / n
    radii = [1.0]
    while True:
        rho = radii[-1]
        h = min(1.0 / n, 1.0 / m + GRADING * (1.0 - rho))
        if rho - h < 0.5 * h:
            break
        radii.append(rho - h)
    return np.array([0.0, *radii[::-1]])


def quarter_disk(divisions: int, surface_divisions: int | None = None) -> MeshArrays:
    """Build the quadratic quarter-disk mesh.

    Parameters
    ----------
    divisions : int
        Core divisions ``n`` (>= 2): element size about ``1 / n`` away from the surface.
    surface_divisions : int, optional
        Surface divisions ``m >= n``: element size ``1 / m`` along the curved boundary, graded
        inwards (default ``n``, a uniform mesh).

    Returns
    -------
    MeshArrays
        Nodes ``(r, z)`` and 6-node cells (DOLFINx ordering).
    """
    n = int(divisions)
    m = n if surface_divisions is None else int(surface_divisions)
    if n < 2 or m < n:
        raise ValueError(f"need surface_divisions >= divisions >= 2, got ({divisions}, {m})")
    radii = ring_radii(n, m)
    pts = [np.zeros((1, 2))]
    for k in range(1, radii.size):
        rho = radii[k]
        h = rho - radii[k - 1] if k < radii.size - 1 else 1.0 / m
        n_arc = max(1, round(rho * np.pi / 2 / h))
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
    keep = np.abs(area) > 1e-12 / m**2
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
    return MeshArrays(x=x, cells=cells, divisions=(n, m))


def _signed_area2(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
