"""Per-frame image analysis: pure functions of one frame's pixels.

The stages, in the order a frame goes through them:

- :mod:`~sdt_pipeline.image.segment`: the bright bead on a block-averaged copy of the frame
  (background model, automatic threshold, connected components) -> :class:`Segmentation`;
- :mod:`~sdt_pipeline.image.background`: the smooth background of a coarse frame
  (:func:`fit_background`);
- :mod:`~sdt_pipeline.image.walls`: the capillary axis from the images of its two walls
  -> :class:`WallAxis`;
- :mod:`~sdt_pipeline.image.profiles`: where the edge profiles lie, across the coarse outline;
- :mod:`~sdt_pipeline.image.edges`: sub-pixel edge points from a projection-aware edge model
  fitted on profiles across the coarse outline -> :class:`EdgeFit`;
- :mod:`~sdt_pipeline.image.shape`: the bead as a body of revolution (length, width, volume,
  centroid) -> :class:`BeadShape`.

Liquid drops also use :mod:`~sdt_pipeline.image.polarity` (a bright object on dark, or a dark
silhouette on bright? -> :class:`Polarity`), :mod:`~sdt_pipeline.image.brightfield` (backlit
frames: the silhouette -> :class:`Silhouette`, its outer step edge); a fluorescent drop's
edges with its fitted shape are :mod:`sdt_pipeline.drop.edges`'.

:mod:`~sdt_pipeline.image.axis` fixes the coordinates they share (``(row, col)`` pixels, the
axis frame of :func:`axis_vectors`). Turning these into per-frame rows in physical units is
:mod:`sdt_pipeline.measure`'s.

Each name is imported from its module when first used (:mod:`sdt_pipeline._lazy`), so that
using one module does not import the others.
"""

from typing import TYPE_CHECKING

from sdt_pipeline._lazy import lazy_exports

if TYPE_CHECKING:
    from sdt_pipeline.image.axis import axis_vectors
    from sdt_pipeline.image.background import fit_background
    from sdt_pipeline.image.brightfield import Silhouette, fit_step_edges, segment_silhouette
    from sdt_pipeline.image.edges import EdgeFit, blurred_edge, fit_edges
    from sdt_pipeline.image.polarity import Polarity, detect_polarity
    from sdt_pipeline.image.segment import (
        OUTLINE_LEVEL,
        Segmentation,
        coarse_to_full,
        downsample,
        saturation_level,
        segment_bead,
    )
    from sdt_pipeline.image.shape import BeadShape, bead_shape
    from sdt_pipeline.image.walls import WallAxis, find_walls

# name -> the module that defines it (imported when the name is first used)
_EXPORTS = {
    "axis_vectors": "axis",
    "Silhouette": "brightfield",
    "fit_step_edges": "brightfield",
    "segment_silhouette": "brightfield",
    "EdgeFit": "edges",
    "blurred_edge": "edges",
    "fit_edges": "edges",
    "Polarity": "polarity",
    "detect_polarity": "polarity",
    "OUTLINE_LEVEL": "segment",
    "Segmentation": "segment",
    "coarse_to_full": "segment",
    "downsample": "segment",
    "fit_background": "background",
    "saturation_level": "segment",
    "segment_bead": "segment",
    "BeadShape": "shape",
    "bead_shape": "shape",
    "WallAxis": "walls",
    "find_walls": "walls",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())

__all__ = [
    "OUTLINE_LEVEL",
    "BeadShape",
    "EdgeFit",
    "Polarity",
    "Segmentation",
    "Silhouette",
    "WallAxis",
    "axis_vectors",
    "bead_shape",
    "blurred_edge",
    "coarse_to_full",
    "detect_polarity",
    "downsample",
    "find_walls",
    "fit_background",
    "fit_edges",
    "fit_step_edges",
    "saturation_level",
    "segment_bead",
    "segment_silhouette",
]
