"""Overlays: a recorded frame with the detected bead contour and the predicted FE contour.

:func:`overlay_contours` chooses the frame and computes both contours (:class:`OverlayData`);
:func:`overlay_figure` / :func:`render_overlay_png` draw them.

Like Fig. 6 of the paper, the model contour (at the fitted G0 and Gamma) is drawn dash-dotted on
the frame, so a reader sees at a glance whether the fitted model reproduces the observed shape.

Coordinates: images are ``(row, col)`` arrays; contours in pixels are ``(N, 2)`` arrays
``*_px_rc`` of (row, col). The model contour ``contour_rz`` is (r, z) in units of R0 from the
pole to the equator (one quarter of the meridian section), as returned by ``solver``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.config import Optics
from sdt_pipeline.figures import default_style, figure_png
from sdt_pipeline.fit import FitResult
from sdt_pipeline.measure import frame_edges, frame_wall_options
from sdt_pipeline.recordings import Recording, read_frame

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

if TYPE_CHECKING:
    # matplotlib itself is imported where a figure is drawn: it is slow to import and most
    # users of this module (the frame-analysis workers, sdt-fit) never draw.
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# Blank margin around the bead in the cropped overlay, as a fraction of the bead's extent, so the
# contour is not drawn on the edge of the picture.
CROP_MARGIN_FRACTION = 0.25

# Length of the scale bar as a fraction of the visible field along the image x, before rounding
# to a 1-2-5 value in micrometres.
SCALE_BAR_FRACTION = 0.2

# Percentiles of the frame's grey levels mapped to black and white: robust against hot pixels.
DISPLAY_PERCENTILES = (0.5, 99.8)

OVERLAY_DPI = 110


def model_contour_px_rc(
    contour_rz: np.ndarray,
    *,
    R0_um: float,
    pixel_size_um: float,
    refractive_index: float,
    center_px_rc: tuple[float, float],
    axis_angle_rad: float = 0.0,
) -> np.ndarray:
    """Map a model meridian contour (R0 units) onto the image as a closed (row, col) polygon.

    Parameters
    ----------
    contour_rz : ndarray, shape (N, 2)
        (r, z) in R0 units, one quarter of the section (r >= 0, z >= 0), pole to equator.
    R0_um : float
        Radius of the undeformed bead, µm.
    pixel_size_um : float
        Object-side pixel size along the capillary axis, µm per pixel.
    refractive_index : float
        Of the outer fluid: across the axis the capillary magnifies by this factor, so a true
        distance ``r`` from the axis appears at ``r * refractive_index``.
    center_px_rc : (float, float)
        Image position (row, col) of the bead's centre, pixels.
    axis_angle_rad : float
        Direction of the capillary axis in the image, as in
        :func:`sdt_pipeline.image.axis_vectors`: the angle θ from the column direction, positive
        toward increasing row (0: horizontal axis, π/2: vertical). The axis frame is
        ``e_z = (sin θ, cos θ)``, ``e_y = (−cos θ, sin θ)`` in (row, col) components.

    Returns
    -------
    ndarray, shape (4N, 2)
        Closed polygon (row, col) in pixels, the four mirrored quarters in order.
    """
    contour_rz = np.asarray(contour_rz, dtype=float)
    if contour_rz.ndim != 2 or contour_rz.shape[1] != 2 or len(contour_rz) < 2:
        raise ValueError(f"contour_rz must have shape (N >= 2, 2), got {contour_rz.shape}")
    if not np.isfinite(axis_angle_rad):
        raise ValueError(f"axis_angle_rad must be finite, got {axis_angle_rad!r}")
    for name, value in (
        ("R0_um", R0_um),
        ("pixel_size_um", pixel_size_um),
        ("refractive_index", refractive_index),
    ):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    r = np.abs(contour_rz[:, 0])
    z = np.abs(contour_rz[:, 1])
    # Order the quarter from the pole (r = 0) to the equator (z = 0), then mirror it.
    if r[0] > r[-1]:
        r, z = r[::-1], z[::-1]
    across = np.concatenate([r, r[::-1], -r, -r[::-1]])
    along = np.concatenate([z, -z[::-1], -z, z[::-1]])
    across_px = across * R0_um * refractive_index / pixel_size_um
    along_px = along * R0_um / pixel_size_um
    e_z = np.array([np.sin(axis_angle_rad), np.cos(axis_angle_rad)])
    e_y = np.array([-np.cos(axis_angle_rad), np.sin(axis_angle_rad)])
    return (
        np.asarray(center_px_rc, dtype=float) + np.outer(along_px, e_z) + np.outer(across_px, e_y)
    )


@dataclass(frozen=True, eq=False)
class OverlayData:
    """What an overlay shows: one frame, the detected and the predicted contours.

    Attributes
    ----------
    image : ndarray
        The frame, ``(row, col)``, float64.
    frame : int
        Its index in the recording.
    detected_px_rc : ndarray or None
        The edge points the frame's measurement used (:func:`sdt_pipeline.measure.frame_edges`)
        ordered around the bead, closed, ``(N + 1, 2)`` (row, col) px; None below 3 points.
    predicted_px_rc : ndarray
        The fitted model's contour at the recording's ω, centred on the frame's bead centroid
        along its axis, ``(M, 2)`` (row, col) px.
    aspect_ratio, aspect_ratio_model : float
        d of this frame and of the model at the recording's ω.
    """

    image: np.ndarray
    frame: int
    detected_px_rc: np.ndarray | None
    predicted_px_rc: np.ndarray
    aspect_ratio: float
    aspect_ratio_model: float


def representative_frame(frames: pd.DataFrame) -> pd.Series | None:
    """The steady, usable frame whose aspect ratio is closest to the recording's median.

    Parameters
    ----------
    frames : DataFrame
        One recording's rows of the frame table (``steady``, ``usable``, ``aspect_ratio``).

    Returns
    -------
    Series or None
        Its row; a usable unsteady one when no frame is steady; None when none is usable.
    """
    good = frames[frames["steady"].astype(bool) & frames["usable"].astype(bool)]
    if good.empty:
        good = frames[frames["usable"].astype(bool)]
    if good.empty:
        return None
    d = good["aspect_ratio"].to_numpy(float)
    # stable argmin: the earliest of equally typical frames
    return good.iloc[int(np.argmin(np.abs(d - np.median(d))))]


def _read_frame(path: Path, index: int) -> np.ndarray:
    """Frame ``index`` of a recording, in its stored dtype (numbered as the analysis numbered
    them: frames lost by the reader keep their numbers)."""
    return read_frame(path, index, native=True)


def _closed_outline(points_rc: np.ndarray) -> np.ndarray | None:
    """Edge points ordered by angle around their mean and closed, for drawing; None if < 3."""
    if len(points_rc) < 3:
        return None
    centre = points_rc.mean(axis=0)
    order = np.argsort(np.arctan2(points_rc[:, 0] - centre[0], points_rc[:, 1] - centre[1]))
    return np.vstack([points_rc[order], points_rc[order][:1]])


def overlay_contours(
    recording: Recording,
    frames: pd.DataFrame,
    result: FitResult,
    optics: Optics,
    *,
    capillary_diameter_mm: float | None = None,
) -> OverlayData | None:
    """The representative steady frame of a recording with its detected and predicted contours.

    Parameters
    ----------
    recording : recordings.Recording
    frames : DataFrame
        The recording's rows of the frame table (``measure.FRAME_COLUMNS``).
    result : fit.FitResult
        The bead's fit (its ``predicted_contour_rz_um``: the FE check's contour when it ran at
        this ω, else the model table's).
    optics : config.Optics
    capillary_diameter_mm : float, keyword-only, optional
        The ``[sample]`` value the recording was measured with: the detected edge is that of
        :func:`sdt_pipeline.measure.frame_edges` with the frame's arguments of the analysis.

    Returns
    -------
    OverlayData or None
        None when no frame of the recording was usable.

    Raises
    ------
    RecordingError
        The frame cannot be read again.
    """
    frame = representative_frame(frames)
    if frame is None:
        return None
    index = int(frame["frame"])
    native = _read_frame(Path(recording.path), index)
    edges = frame_edges(
        native,
        optics=optics,
        capillary_diameter_mm=capillary_diameter_mm,
        **frame_wall_options(frame),
    )
    R0_um = 1e6 * result.R0_m
    omega = float(recording.omega_rad_s)
    predicted = model_contour_px_rc(
        np.asarray(result.predicted_contour_rz_um(omega)) / R0_um,
        R0_um=R0_um,
        pixel_size_um=optics.pixel_size_um,
        refractive_index=optics.refractive_index,
        center_px_rc=(float(frame["centroid_row_px"]), float(frame["centroid_col_px"])),
        axis_angle_rad=float(np.radians(frame["axis_angle_deg"])),
    )
    return OverlayData(
        image=np.asarray(native, dtype=float),
        frame=index,
        detected_px_rc=_closed_outline(edges),
        predicted_px_rc=predicted,
        aspect_ratio=float(frame["aspect_ratio"]),
        aspect_ratio_model=float(result.predict_aspect_ratio(omega)),
    )


def _nice_length(target: float) -> float:
    """The largest 1-2-5 × 10^k value not above ``target`` (> 0)."""
    exponent = np.floor(np.log10(target))
    for mantissa in (5.0, 2.0, 1.0):
        value = mantissa * 10.0**exponent
        if value <= target:
            return float(value)
    return float(10.0**exponent)


def _crop_box(shape: tuple[int, int], contours: Sequence[np.ndarray]) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1) around all contours with a margin, clipped to the image."""
    points = np.concatenate([c for c in contours if c is not None and len(c)], axis=0)
    rmin, cmin = np.nanmin(points, axis=0)
    rmax, cmax = np.nanmax(points, axis=0)
    margin = CROP_MARGIN_FRACTION * max(rmax - rmin, cmax - cmin)
    row0 = int(max(0, np.floor(rmin - margin)))
    row1 = int(min(shape[0], np.ceil(rmax + margin) + 1))
    col0 = int(max(0, np.floor(cmin - margin)))
    col1 = int(min(shape[1], np.ceil(cmax + margin) + 1))
    return row0, row1, col0, col1


def _draw_scale_bar(
    ax: Axes, *, col0: int, row1: int, shape: tuple[int, int], pixel_size_um: float
) -> None:
    """A 1-2-5 µm scale bar with its length, at the lower left of a crop of ``shape`` whose
    first column is ``col0`` and whose end row is ``row1``: yellow outlined in black, so that
    it shows on a dark fluorescence image and on a white backlit one alike."""
    from matplotlib import patheffects

    outline = [patheffects.withStroke(linewidth=3, foreground="black")]
    height, width = shape
    bar_um = _nice_length(SCALE_BAR_FRACTION * width * pixel_size_um)
    bar_px = bar_um / pixel_size_um
    x0 = col0 + 0.05 * width
    y0 = row1 - 0.07 * height
    ax.plot(
        [x0, x0 + bar_px],
        [y0, y0],
        color="yellow",
        lw=3,
        solid_capstyle="butt",
        path_effects=[patheffects.withStroke(linewidth=5.5, foreground="black")],
    )
    ax.text(
        x0 + bar_px / 2,
        y0 - 0.02 * height,
        f"{bar_um:g} µm",
        color="yellow",
        ha="center",
        va="bottom",
        fontsize=9,
        fontweight="bold",
        path_effects=outline,
    )


def render_overlay_png(image: np.ndarray, **kwargs) -> bytes:
    """PNG content of :func:`overlay_figure` (same arguments), drawn in matplotlib's default
    style (whatever the user's matplotlibrc); no timestamp metadata."""
    with default_style():
        return figure_png(overlay_figure(image, **kwargs))


def overlay_figure(
    image: np.ndarray,
    *,
    detected_px_rc: np.ndarray | None,
    predicted_px_rc: np.ndarray | None,
    pixel_size_um: float,
    title: str = "",
    detected_label: str = "detected contour",
    predicted_label: str = "FE model at fitted G0, Γ",
    predicted_colour: str = "white",
) -> Figure:
    """A figure of ``image`` cropped to the bead with both contours drawn on it.

    Parameters
    ----------
    image : ndarray, shape (rows, cols)
        The frame, (row, col), any real dtype.
    detected_px_rc, predicted_px_rc : ndarray, shape (N, 2), or None
        Contours in pixels, (row, col); the detected one is drawn solid, the predicted one white
        and dash-dotted (as in the paper's Fig. 6). ``None`` leaves one out; at least one is
        needed to place the crop.
    pixel_size_um : float
        Object-side pixel size along the capillary axis (for the scale bar), µm per pixel.
    title : str
        Drawn above the picture.
    detected_label, predicted_label : str
        Legend entries.
    predicted_colour : str
        Colour of the predicted contour (white on fluorescence; a backlit drop's bright
        background needs another).

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to any pyplot state (Agg canvas).
    """
    import matplotlib  # lazy: see the TYPE_CHECKING import above

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    image = np.asarray(image, dtype=float)
    if image.ndim != 2:
        raise ValueError(f"image must be 2-D (row, col), got shape {image.shape}")
    contours = [c for c in (detected_px_rc, predicted_px_rc) if c is not None]
    if not contours:
        raise ValueError("at least one of detected_px_rc and predicted_px_rc is needed")
    if not (np.isfinite(pixel_size_um) and pixel_size_um > 0):
        raise ValueError(f"pixel_size_um must be a positive number, got {pixel_size_um!r}")
    row0, row1, col0, col1 = _crop_box(image.shape, contours)
    crop = image[row0:row1, col0:col1]
    lo, hi = np.percentile(crop, DISPLAY_PERCENTILES)
    if hi <= lo:
        hi = lo + 1.0

    height, width = crop.shape
    fig_width_in = 7.0
    # the image spans ~85 % of the width; title and axis labels need ~1.1 in of height
    fig_height_in = float(np.clip(0.85 * fig_width_in * height / width + 1.1, 3.0, 9.0))
    fig = Figure(figsize=(fig_width_in, fig_height_in), dpi=OVERLAY_DPI, layout="constrained")
    ax = fig.add_subplot()
    # Pixel centres at integer (col, row), matching the (row, col) contour coordinates.
    extent = (col0 - 0.5, col1 - 0.5, row1 - 0.5, row0 - 0.5)
    ax.imshow(crop, cmap="gray", vmin=lo, vmax=hi, extent=extent, interpolation="nearest")
    if predicted_px_rc is not None:
        closed = np.vstack([predicted_px_rc, predicted_px_rc[:1]])
        ax.plot(
            closed[:, 1],
            closed[:, 0],
            color=predicted_colour,
            lw=1.8,
            ls="-.",
            label=predicted_label,
        )
    if detected_px_rc is not None:
        # thin and on top, so that the dash-dotted model line stays visible around it
        ax.plot(
            detected_px_rc[:, 1],
            detected_px_rc[:, 0],
            color="#00b4ff",
            lw=0.8,
            label=detected_label,
        )
    _draw_scale_bar(ax, col0=col0, row1=row1, shape=crop.shape, pixel_size_um=pixel_size_um)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("image column (px)")
    ax.set_ylabel("image row (px)")
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.6)
    return fig
