"""The shape measurement's stated accuracy: the edge model's bias on the aspect ratio.

:data:`ASPECT_RATIO_REL_ACCURACY` bounds the bias on beads many pixels across; at coarse pixels
the bias grows as the pixel over the bead's width (:data:`EDGE_BIAS_PER_PIXEL`), and
:func:`aspect_ratio_rel_accuracy` gives the larger of the two.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ASPECT_RATIO_REL_ACCURACY", "EDGE_BIAS_PER_PIXEL", "aspect_ratio_rel_accuracy"]

#: Relative accuracy (1 sigma) of a measured aspect ratio beyond its frame-to-frame scatter:
#: the bias of the edge model on renders with known truth was 0.015-0.06 % over d = 1-6 (tilt,
#: blur up to 6 um, noise; tests/test_measure_accuracy.py enforces 0.3 %). The fit propagates
#: it as the shape measurement's systematic error; G0 and Gamma are ~10x more sensitive to a
#: bias that changes across the d range than to a common one, hence a conservative value.
ASPECT_RATIO_REL_ACCURACY = 5e-4
#: The edge model's relative bias on d per apparent pixel over d_min, bounded: renders of
#: neo-Hookean beads (R0 800 and 400 µm, d 1.5-3.9, binning 2 and 4, PSF 2.5 and 6 µm, 8- and
#: 16-bit cameras, two seeds each) measured d high by (0.07-0.17) × pixel / d_min, the same
#: ratio at both binnings: up to 7e-4 at binning 2 (a 400 µm bead), 16e-4 at binning 4
#: (9.2 µm pixels), beyond the fixed value; R0 800 µm at binning 1: 0.3e-4 and 3.3e-4.
EDGE_BIAS_PER_PIXEL = 0.2


def aspect_ratio_rel_accuracy(pixel_um: float, d_min_um: ArrayLike) -> float:
    """The stated relative accuracy of the measured d of a bead's speeds.

    Parameters
    ----------
    pixel_um : float
        Apparent pixel size in the object (the pixel over the refractive index, µm).
    d_min_um : array_like
        The speeds' widths (µm); the narrowest sets the accuracy of all (NaN ignored).

    Returns
    -------
    float
        ``max(ASPECT_RATIO_REL_ACCURACY, EDGE_BIAS_PER_PIXEL × pixel / min d_min)``: one edge
        bias, bounded by the fixed value on fine pixels and by the pixel term on coarse ones.
    """
    d_min = np.asarray(d_min_um, dtype=float)
    d_min = d_min[np.isfinite(d_min) & (d_min > 0)]
    if not d_min.size or not np.isfinite(pixel_um):
        return ASPECT_RATIO_REL_ACCURACY
    return float(max(ASPECT_RATIO_REL_ACCURACY, EDGE_BIAS_PER_PIXEL * pixel_um / d_min.min()))
