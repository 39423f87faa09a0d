"""What the recording rules of both sample kinds share, a bead's and a liquid drop's.

- :func:`median_walls`: a recording's capillary axis from the frames that saw the walls;
- :data:`MIN_FRAMES`: the fewest frames whose scatter says something (a steady run, a plateau,
  a speed's own error).

Its own module, below those that use it (:mod:`~sdt_pipeline.measure.spans`,
:mod:`~sdt_pipeline.measure.recording`, :mod:`~sdt_pipeline.drop.recording`, the
aggregations), so that none of them imports another for it (no import circle). No pandas, no
scipy: the frame workers import it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sdt_pipeline.image import WallAxis

__all__ = ["MIN_FRAMES", "median_walls"]

#: Fewer steady frames than this: the standard error is unreliable (and no transient is told).
MIN_FRAMES = 5


def median_walls(rows: Sequence[dict]) -> WallAxis | None:
    """The capillary axis from the frames that saw the walls (median of each quantity)."""
    seen = [r for r in rows if np.isfinite(r["wall_row_px"])]
    if not seen:
        return None
    angles = np.array([r["wall_angle_deg"] for r in seen], float)
    finite = angles[np.isfinite(angles)]
    return WallAxis(
        point_rc=(
            float(np.median([r["wall_row_px"] for r in seen])),
            float(np.median([r["wall_col_px"] for r in seen])),
        ),
        angle_rad=float(np.radians(np.median(finite))) if finite.size else np.nan,
        separation_px=float(np.median([r["wall_separation_px"] for r in seen])),
    )
