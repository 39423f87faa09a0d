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
#: the frame linearised), the spread of the detector's offsets over rim models (flat, thin,
#: thick, ramp, exponential, lensing spot; a ray-model rim through a defocus PSF), cameras of
#: gamma 0.45-1 and blurs of 0.9-1.4 px: −0.16 to +0.06 px, rms 0.04; backlit without it, the
#: offsets through undeclared gammas too (to −1.3 px, covered at 2 σ); fluorescence, the
#: projection edge model's (synthetic drops, ~0.1 px).
EDGE_COMMON_PX = {"brightfield": 0.1, "brightfield, response not declared": 0.7,
                  "fluorescence": 0.1}  # fmt: skip
#: Caps against sides (image px, 1 σ): backlit, the differences seen on those renders (rms
#: 0.09 px, −0.43 px once: a 2 px rim through gamma 0.45; undeclared gammas to −0.34 px) with
#: room for a wobbling axis and oblique profiles; fluorescence, the largest seen.
EDGE_DIFFERENTIAL_PX = {"brightfield": 0.1, "brightfield, response not declared": 0.15,
                        "fluorescence": 0.03}  # fmt: skip
#: Backlit: a blur wider than this (px, the edge fit's median ``edge_sigma_px``) hides a rim
#: narrower than it, and the edge is then uncertain by more: both parts grow by
#: EDGE_BLUR_PX_PER_PX for each px of blur beyond (offsets to +0.84 px at 2.2 px of blur).
EDGE_RESOLVED_BLUR_PX, EDGE_BLUR_PX_PER_PX = 1.5, 0.35


def edge_rel_error(
    *,
    imaging: str,
    aspect_ratio: ArrayLike,
    length_px: ArrayLike,
    width_apparent_px: ArrayLike,
    blur_px: ArrayLike | None = None,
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
    blur_px : array_like, keyword-only, optional
        The edge fit's blur (px); backlit, beyond :data:`EDGE_RESOLVED_BLUR_PX` it widens both
        parts (:data:`EDGE_BLUR_PX_PER_PX`).

    Returns
    -------
    ndarray
        ``δΓ / Γ`` (NaN where L/D is not above 1).
    """
    common, diff = EDGE_COMMON_PX[imaging], EDGE_DIFFERENTIAL_PX[imaging]
    if blur_px is not None and imaging.startswith("brightfield"):
        wider = EDGE_BLUR_PX_PER_PX * np.maximum(
            np.asarray(blur_px, float) - EDGE_RESOLVED_BLUR_PX, 0
        )
        common, diff = common + wider, diff + wider
    g = vonnegut_log_slope(aspect_ratio)
    inv_l = 1.0 / np.asarray(length_px, dtype=float)
    inv_w = 1.0 / np.asarray(width_apparent_px, dtype=float)
    part_common = 2.0 * common * (g * inv_l + (3.0 - g) * inv_w)
    part_diff = diff * (g * inv_l - (3.0 - g) * inv_w)
    return np.hypot(part_common, part_diff)
