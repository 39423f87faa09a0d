"""The frames of one recording at one rotation speed: transients, jitter, dust, noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from sdt_pipeline.synth.geometry import SynthInputError, contour_aspect_ratio, contour_profile
from sdt_pipeline.synth.render import random_dust, render_frame
from sdt_pipeline.synth.settings import RenderSettings
from sdt_pipeline.synth.shapes import stretched_contour

__all__ = [
    "FRAME_COLUMNS",
    "TRANSIENT_DECAY",
    "render_recording",
]

# Each transient frame keeps this fraction of the previous frame's gap to the steady shape (and
# offset): the relaxation after a change of speed, sampled at about one frame per half-life.
TRANSIENT_DECAY = 0.5

# Columns of the per-frame truth table of a recording (true, unmagnified lengths).
FRAME_COLUMNS = (
    "frame",
    "transient",
    "aspect_ratio",
    "d_max_um",
    "d_min_um",
    "centre_row_px",
    "centre_col_px",
    "offset_um",
    "offset_apparent_um",
)


def _footprint(
    contours: list[NDArray],
    centres: list[NDArray],
    offsets: list[float],
    *,
    settings: RenderSettings,
    tilt_deg: float,
) -> NDArray:
    """Union of the frames' bead masks (where the exact path length is > 0)."""
    mask = np.zeros(settings.frame_shape, dtype=bool)
    for contour, centre, offset in zip(contours, centres, offsets, strict=True):
        img = render_frame(
            contour,
            settings=settings,
            centre_px_rc=tuple(centre),
            tilt_deg=tilt_deg,
            offset_um=offset,
            exact=True,
        )
        mask |= img > 0
    return mask


def _touches_border(mask: NDArray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def render_recording(
    contour_rz_um: ArrayLike,
    *,
    rng: np.random.Generator,
    settings: RenderSettings | None = None,
    n_frames: int = 6,
    n_transient: int = 2,
    start_aspect_ratio: float = 1.0,
    centre_px_rc: tuple[float, float] | None = None,
    tilt_deg: float = 0.0,
    offset_um: float = 0.0,
    transient_offset_um: float = 20.0,
    jitter_px: float = 0.3,
    dust_px_rc: ArrayLike | None = None,
    allow_clipping: bool = False,
) -> tuple[NDArray, pd.DataFrame]:
    """Render the frames of one recording at one rotation speed.

    The first ``n_transient`` frames show the bead still settling: its aspect ratio relaxes from
    ``start_aspect_ratio`` towards the steady one, frame ``i`` keeping ``TRANSIENT_DECAY**(i+1)``
    of the gap (volume kept, see :func:`stretched_contour`), and it sits ``transient_offset_um``
    times the same factor further off the axis. Every frame's centre jitters by a Gaussian of
    ``jitter_px`` in row and column. Dust is the same in every frame.

    Parameters
    ----------
    contour_rz_um : (N, 2) array_like
        Steady meridian contour (µm, ``r, z``, pole to equator).
    rng : numpy.random.Generator
        Source of all randomness.
    settings : RenderSettings, optional
        Optics and camera (default ``RenderSettings()``).
    n_frames, n_transient : int, optional
        Frames in the recording, of which the first ``n_transient`` are transient.
    start_aspect_ratio : float, optional
        Aspect ratio the transient starts from (the previous speed's, 1 from rest).
    centre_px_rc : (float, float), optional
        Mean ``(row, col)`` of the image of the axis point at the bead's equator (default the
        frame centre).
    tilt_deg : float, optional
        Tilt of the axis (see :func:`render_frame`).
    offset_um : float, optional
        Steady true offset of the bead from the axis (e.g. :func:`buoyancy_offset_um`).
    transient_offset_um : float, optional
        Extra offset of the transient frames before decay.
    jitter_px : float, optional
        Standard deviation of the centre's frame-to-frame jitter (px).
    dust_px_rc : (K, 4) array_like, optional
        Dust specks (see :func:`render_frame`); default :func:`random_dust` away from the bead.
    allow_clipping : bool, optional
        Allow the bead to touch the frame's border (otherwise :class:`SynthInputError`).

    Returns
    -------
    frames : ndarray, shape (n_frames, rows, cols)
        ``uint8``/``uint16`` frames, each ``(row, col)``.
    truth : pandas.DataFrame
        One row per frame, columns ``FRAME_COLUMNS`` (true geometry of each frame).
    """
    s = settings if settings is not None else RenderSettings()
    _check_recording(n_frames, n_transient, start_aspect_ratio, jitter_px)
    steady = np.asarray(contour_rz_um, dtype=float)
    rows, cols = s.frame_shape
    base = (
        np.array([(rows - 1) / 2.0, (cols - 1) / 2.0])
        if centre_px_rc is None
        else np.asarray(centre_px_rc, dtype=float)
    )
    poses = _frame_poses(
        steady,
        base,
        rng=rng,
        settings=s,
        n_frames=n_frames,
        n_transient=n_transient,
        start_aspect_ratio=start_aspect_ratio,
        offset_um=offset_um,
        transient_offset_um=transient_offset_um,
        jitter_px=jitter_px,
    )
    footprint = _footprint(
        poses.contours, poses.centres, poses.offsets, settings=s, tilt_deg=tilt_deg
    )
    if not allow_clipping and _touches_border(footprint):
        raise SynthInputError(
            f"the bead (d = {contour_aspect_ratio(steady):.3g}, length "
            f"{poses.records[-1]['d_max_um']:.0f} µm) does not fit in the {rows} x {cols} px "
            f"frame at {s.pixel_size_um} µm/px; use a larger frame, smaller pixels or "
            "allow_clipping"
        )
    dust = (
        random_dust(s, rng, avoid_mask=footprint)
        if dust_px_rc is None
        else np.asarray(dust_px_rc, dtype=float).reshape(-1, 4)
    )
    frames = _render_poses(poses, settings=s, tilt_deg=tilt_deg, dust=dust, rng=rng)
    return frames, pd.DataFrame.from_records(poses.records, columns=list(FRAME_COLUMNS))


def _render_poses(
    poses: _Poses,
    *,
    settings: RenderSettings,
    tilt_deg: float,
    dust: NDArray,
    rng: np.random.Generator,
) -> NDArray:
    """Every frame rendered, in order (each frame's noise drawn from ``rng`` in turn)."""
    return np.stack(
        [
            render_frame(
                contour,
                settings=settings,
                centre_px_rc=tuple(centre),
                tilt_deg=tilt_deg,
                offset_um=offset,
                dust_px_rc=dust,
                rng=rng,
            )
            for contour, centre, offset in zip(
                poses.contours, poses.centres, poses.offsets, strict=True
            )
        ]
    )


def _check_recording(
    n_frames: int, n_transient: int, start_aspect_ratio: float, jitter_px: float
) -> None:
    """:class:`SynthInputError` for a frame count, transient, start or jitter out of range."""
    if not (int(n_frames) == n_frames and n_frames >= 1):
        raise SynthInputError(f"n_frames: must be an int >= 1, got {n_frames!r}")
    if not (int(n_transient) == n_transient and 0 <= n_transient < n_frames):
        raise SynthInputError(f"n_transient: must be an int in [0, n_frames), got {n_transient!r}")
    if not start_aspect_ratio >= 1.0:
        raise SynthInputError(f"start_aspect_ratio: must be >= 1, got {start_aspect_ratio!r}")
    if not jitter_px >= 0:
        raise SynthInputError(f"jitter_px: must be >= 0, got {jitter_px!r}")


@dataclass(frozen=True)
class _Poses:
    """Each frame's contour, centre (px) and offset (µm), and its truth record."""

    contours: list[NDArray]
    centres: list[NDArray]
    offsets: list[float]
    records: list[dict]


def _frame_poses(
    steady: NDArray,
    base: NDArray,
    *,
    rng: np.random.Generator,
    settings: RenderSettings,
    n_frames: int,
    n_transient: int,
    start_aspect_ratio: float,
    offset_um: float,
    transient_offset_um: float,
    jitter_px: float,
) -> _Poses:
    """The shape, place and truth of every frame (the transient relaxing, the centre jittered:
    one draw of ``rng`` per frame, in order)."""
    d_steady = contour_aspect_ratio(steady)
    poses = _Poses([], [], [], [])
    for i in range(n_frames):
        transient = i < n_transient
        if transient:
            remaining = TRANSIENT_DECAY ** (i + 1)
            d = d_steady + (start_aspect_ratio - d_steady) * remaining
            contour = stretched_contour(steady, d)
            offset = offset_um + transient_offset_um * remaining
        else:
            contour, offset = steady, offset_um
        centre = base + rng.normal(0.0, jitter_px, size=2) if jitter_px > 0 else base.copy()
        prof = contour_profile(contour)
        poses.contours.append(contour)
        poses.centres.append(centre)
        poses.offsets.append(offset)
        poses.records.append(
            {
                "frame": i,
                "transient": transient,
                "aspect_ratio": prof.half_length_um / prof.r_max_um,
                "d_max_um": 2.0 * prof.half_length_um,
                "d_min_um": 2.0 * prof.r_max_um,
                "centre_row_px": centre[0],
                "centre_col_px": centre[1],
                "offset_um": offset,
                "offset_apparent_um": settings.refractive_index * offset,
            }
        )
    return poses
