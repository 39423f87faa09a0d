"""The part of a drop's Γ error that comes from where its edge is: a systematic, per imaging mode.

An edge detector places the outline a little off the true silhouette, by an amount set by how
the drop looks (the rim's shape inside the edge, the camera's response curve, the blur), not by
noise: it does not average out over frames or speeds. Measured on backlit renders of several
rim models and camera responses (``sdt-synth --rim ...``; docs/drop_analysis.md, "The edge's
systematic"), the outline sits up to about half a pixel outside (a rim recovering inward) or a
pixel inside (a flat rim seen through a gamma 0.45 camera) the silhouette, the same all around
to a few hundredths of a pixel. The model: the apparent outline moved out by a common shift
``δc`` (:data:`EDGE_COMMON_PX`, 1 σ), and its caps against its sides by a differential
``δd`` (:data:`EDGE_DIFFERENTIAL_PX`).

Γ = f(L/D) Δρ ω² D³ / 32 with ``g = d ln f / d ln(L/D)``
(:func:`solver.drop.vonnegut_log_slope`); an outward shift ``δ`` of the caps lengthens ``L`` by
``2δ``, of the sides the apparent width ``W = n D`` by ``2δ``, so (lengths in image px)::

    d ln Γ = 2 δ_L g / L + 2 δ_W (3 − g) / W
    common (δ_L = δ_W = δc):       2 δc [g / L + (3 − g) / W]
    differential (δ_L = −δ_W = δd/2):  δd [g / L − (3 − g) / W]

and the two add in quadrature. Near the sphere ``g`` is large (about −10 at L/D = 1.1), so the
edge dominates Γ's error there: the shape's departure from a circle is a few pixels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.drop import vonnegut_log_slope

__all__ = ["EDGE_COMMON_PX", "EDGE_DIFFERENTIAL_PX", "edge_rel_error"]

#: Common shift of the outline (image px, 1 σ) per imaging mode (docs/drop_analysis.md, "The
#: edge's systematic"): backlit with the camera's response declared (``[optics] camera_gamma``,
#: the frame linearised), the spread of the detector's offsets over the rim models (−0.05 to
#: +0.35 px); backlit without it, the offsets through cameras of gamma 0.45-1 too (to −1.7 px,
#: covered at 2.5 σ); fluorescence, the projection edge model's (synthetic drops, ~0.1 px).
EDGE_COMMON_PX = {"brightfield": 0.25, "brightfield, response not declared": 0.7,
                  "fluorescence": 0.1}  # fmt: skip
#: Caps against sides (image px, 1 σ): backlit, the largest difference seen (0.02 px in one
#: frame) with room for a wobbling axis and oblique profiles; fluorescence likewise.
EDGE_DIFFERENTIAL_PX = {"brightfield": 0.05, "brightfield, response not declared": 0.05,
                        "fluorescence": 0.03}  # fmt: skip


def edge_rel_error(
    *,
    imaging: str,
    aspect_ratio: ArrayLike,
    length_px: ArrayLike,
    width_apparent_px: ArrayLike,
) -> NDArray:
    """The relative error of Γ from the edge's position (see the module docstring).

    Parameters
    ----------
    imaging : str, keyword-only
        A key of :data:`EDGE_COMMON_PX` (the imaging mode; a backlit one whose camera response
        was not declared has its own): sets ``δc`` and ``δd``.
    aspect_ratio : array_like, keyword-only
        True L/D.
    length_px, width_apparent_px : array_like, keyword-only
        L and the apparent width ``n D`` in image px.

    Returns
    -------
    ndarray
        ``δΓ / Γ`` (NaN where L/D is not above 1).
    """
    common, diff = EDGE_COMMON_PX[imaging], EDGE_DIFFERENTIAL_PX[imaging]
    g = vonnegut_log_slope(aspect_ratio)
    inv_l = 1.0 / np.asarray(length_px, dtype=float)
    inv_w = 1.0 / np.asarray(width_apparent_px, dtype=float)
    part_common = 2.0 * common * (g * inv_l + (3.0 - g) * inv_w)
    part_diff = diff * (g * inv_l - (3.0 - g) * inv_w)
    return np.hypot(part_common, part_diff)
