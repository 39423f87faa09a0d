"""The image coordinates and the capillary-axis frame shared by the image stages.

Images and points are ``(row, col)`` pixels, pixel centres at integers. The axis direction is
given by its angle ``θ`` from the column direction, positive toward increasing row (so a
vertical axis has ``θ = π/2``). The axis frame has unit vectors ``e_z = (sin θ, cos θ)`` and
``e_y = (−cos θ, sin θ)`` in ``(row, col)`` components: for a horizontal axis ``+z`` is along
increasing column and ``+y`` *up* the image (decreasing row), as in :mod:`sdt_pipeline.synth`.
Heights across the axis are *apparent* (magnified by the refractive index ``n``) until divided
by ``n``; :class:`~sdt_pipeline.image.shape.BeadShape` says which is which in each name.
"""

from __future__ import annotations

import numpy as np

__all__ = ["axis_vectors"]


def axis_vectors(angle_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors ``e_z`` (along the axis) and ``e_y`` (across it), ``(row, col)`` components."""
    s, c = np.sin(angle_rad), np.cos(angle_rad)
    return np.array([s, c]), np.array([-c, s])
