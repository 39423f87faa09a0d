"""Compatibility module: the sub-pixel edges, the capillary walls and the bead's shape.

They now live in :mod:`sdt_pipeline.image` (:mod:`~sdt_pipeline.image.edges`,
:mod:`~sdt_pipeline.image.walls`, :mod:`~sdt_pipeline.image.shape`,
:mod:`~sdt_pipeline.image.axis`); this module keeps the import path
``sdt_pipeline.boundary`` working.
"""

from sdt_pipeline.image.axis import axis_vectors
from sdt_pipeline.image.edges import EdgeFit, blurred_edge, fit_edges
from sdt_pipeline.image.shape import BeadShape, bead_shape
from sdt_pipeline.image.walls import WallAxis, find_walls

__all__ = [
    "BeadShape",
    "EdgeFit",
    "WallAxis",
    "axis_vectors",
    "bead_shape",
    "blurred_edge",
    "find_walls",
    "fit_edges",
]
