"""Overlay geometry (model contour → image pixels) and the overlay picture, on data made here."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from sdt_pipeline.overlay import (
    _closed_outline,
    _crop_box,
    _nice_length,
    model_contour_px_rc,
    overlay_figure,
    render_overlay_png,
    representative_frame,
)

N_REFRACTIVE = 1.3


def _quarter_ellipse(a_r: float, b_z: float, n: int = 50) -> np.ndarray:
    """(r, z) from the pole (0, b_z) to the equator (a_r, 0)."""
    t = np.linspace(0.0, np.pi / 2, n)
    return np.column_stack([a_r * np.sin(t), b_z * np.cos(t)])


def test_sphere_maps_to_ellipse_magnified_across_the_axis():
    px = model_contour_px_rc(
        _quarter_ellipse(1.0, 1.0),
        R0_um=500.0,
        pixel_size_um=2.5,
        refractive_index=N_REFRACTIVE,
        center_px_rc=(300.0, 400.0),
    )
    rows, cols = px[:, 0], px[:, 1]
    # along the axis (columns): R0 / pixel size; across (rows): magnified by n
    assert cols.max() - 400.0 == pytest.approx(200.0)
    assert 400.0 - cols.min() == pytest.approx(200.0)
    assert rows.max() - 300.0 == pytest.approx(200.0 * N_REFRACTIVE)
    assert 300.0 - rows.min() == pytest.approx(200.0 * N_REFRACTIVE)
    # every point on the ellipse (x/a)^2 + (y/b)^2 = 1
    u = (cols - 400.0) / 200.0
    v = (rows - 300.0) / (200.0 * N_REFRACTIVE)
    np.testing.assert_allclose(u**2 + v**2, 1.0, atol=1e-12)
    # closed and ordered: consecutive points are close (no jump across the figure)
    steps = np.hypot(*np.diff(np.vstack([px, px[:1]]), axis=0).T)
    assert steps.max() < 0.1 * 200.0


def test_prolate_bead_vertical_and_tilted_axis():
    quarter = _quarter_ellipse(0.5, 2.0)[::-1]  # given equator first: must be reordered
    horizontal = model_contour_px_rc(
        quarter, R0_um=100.0, pixel_size_um=1.0, refractive_index=1.0, center_px_rc=(50, 60)
    )
    vertical = model_contour_px_rc(
        quarter,
        R0_um=100.0,
        pixel_size_um=1.0,
        refractive_index=1.0,
        center_px_rc=(50, 60),
        axis_angle_rad=np.pi / 2,
    )
    assert np.ptp(horizontal[:, 1]) == pytest.approx(400.0)
    assert np.ptp(horizontal[:, 0]) == pytest.approx(100.0)
    assert np.ptp(vertical[:, 0]) == pytest.approx(400.0)
    assert np.ptp(vertical[:, 1]) == pytest.approx(100.0)
    # tilted by 30°: the pole lies along e_z = (sin θ, cos θ) from the centre
    theta = np.radians(30.0)
    tilted = model_contour_px_rc(
        quarter,
        R0_um=100.0,
        pixel_size_um=1.0,
        refractive_index=1.0,
        center_px_rc=(50, 60),
        axis_angle_rad=theta,
    )
    far = tilted[np.argmax(np.hypot(tilted[:, 0] - 50, tilted[:, 1] - 60))]
    direction = (far - [50, 60]) / np.hypot(*(far - [50, 60]))
    assert abs(direction @ [np.sin(theta), np.cos(theta)]) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"R0_um": -1.0},
        {"pixel_size_um": 0.0},
        {"refractive_index": float("nan")},
        {"axis_angle_rad": float("inf")},
    ],
)
def test_bad_geometry_is_refused(kwargs):
    args = {
        "R0_um": 100.0,
        "pixel_size_um": 1.0,
        "refractive_index": 1.0,
        "center_px_rc": (0, 0),
    } | kwargs
    with pytest.raises(ValueError):
        model_contour_px_rc(_quarter_ellipse(1, 1), **args)


def test_nice_length_and_crop():
    assert _nice_length(437.0) == 200.0
    assert _nice_length(0.7) == 0.5
    assert _nice_length(10.0) == 10.0
    box = _crop_box((100, 200), [np.array([[40.0, 50.0], [60.0, 150.0]])])
    row0, row1, col0, col1 = box
    assert row0 <= 40 and row1 > 60 and col0 <= 50 and col1 > 150
    assert row0 >= 0 and row1 <= 100 and col0 >= 0 and col1 <= 200


def _bead_image(shape=(240, 320), center=(120.0, 160.0), semi=(40.0, 90.0)):
    rows, cols = np.indices(shape, dtype=float)
    inside = ((rows - center[0]) / semi[0]) ** 2 + ((cols - center[1]) / semi[1]) ** 2 <= 1
    return np.where(inside, 200.0, 10.0)


def _decode(png: bytes) -> np.ndarray:
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    return imread(io.BytesIO(png))


def test_overlay_draws_both_contours_on_the_cropped_frame():
    image = _bead_image()
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    detected = np.column_stack([120 + 40 * np.sin(t), 160 + 90 * np.cos(t)])
    predicted = model_contour_px_rc(
        _quarter_ellipse(40.0 / 1.2, 90.0),
        R0_um=1.0,
        pixel_size_um=1.0,
        refractive_index=1.2,
        center_px_rc=(120.0, 160.0),
    )
    fig = overlay_figure(
        image,
        detected_px_rc=detected,
        predicted_px_rc=predicted,
        pixel_size_um=2.3,
        title="B1, 9000 rpm",
    )
    (ax,) = fig.axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    model_line = lines["FE model at fitted G0, Γ"]
    assert model_line.get_linestyle() == "-." and model_line.get_color() == "white"
    np.testing.assert_allclose(model_line.get_xdata()[:-1], predicted[:, 1])
    np.testing.assert_allclose(model_line.get_ydata()[:-1], predicted[:, 0])
    detected_line = lines["detected contour"]
    np.testing.assert_allclose(detected_line.get_xdata(), detected[:, 1])
    assert detected_line.get_zorder() >= model_line.get_zorder()
    # cropped around the bead with a margin, rows increasing downwards like the image
    x0, x1 = ax.get_xlim()
    y_bottom, y_top = ax.get_ylim()
    assert x0 < 70 and x1 > 250 and x1 - x0 < image.shape[1]
    assert y_top < 80 < 160 < y_bottom
    assert ax.get_xlabel() == "image column (px)" and ax.get_title() == "B1, 9000 rpm"
    assert any(text.get_text().endswith("µm") for text in ax.texts)  # the scale bar
    png = _decode(
        render_overlay_png(
            image, detected_px_rc=detected, predicted_px_rc=predicted, pixel_size_um=2.3
        )
    )
    assert png.ndim == 3 and png.shape[0] > 200 and png.shape[1] > 400


def test_overlay_needs_a_contour_and_a_2d_image():
    with pytest.raises(ValueError, match="at least one"):
        render_overlay_png(
            _bead_image(), detected_px_rc=None, predicted_px_rc=None, pixel_size_um=1.0
        )
    with pytest.raises(ValueError, match="2-D"):
        render_overlay_png(
            np.zeros((4, 4, 3)),
            detected_px_rc=np.zeros((3, 2)),
            predicted_px_rc=None,
            pixel_size_um=1.0,
        )


def test_representative_frame_is_the_typical_steady_usable_one():
    frames = pd.DataFrame(
        {
            "frame": [0, 1, 2, 3, 4],
            "steady": [False, True, True, True, True],
            "usable": [True, True, False, True, True],
            "aspect_ratio": [1.50, 1.20, 1.30, 1.30, 1.40],
        }
    )
    # steady and usable: frames 1, 3, 4; median 1.30
    assert int(representative_frame(frames)["frame"]) == 3
    # none steady: the usable ones; equally typical frames give the earliest
    unsteady = frames.assign(steady=False, aspect_ratio=[1.0, 2.0, 9.0, 3.0, 4.0])
    assert int(representative_frame(unsteady)["frame"]) == 1
    assert representative_frame(frames.assign(usable=False)) is None


def test_closed_outline_orders_points_around_their_centre():
    square = np.array([[0.0, 0.0], [2.0, 2.0], [0.0, 2.0], [2.0, 0.0]])
    outline = _closed_outline(square)
    assert np.array_equal(outline[0], outline[-1]) and len(outline) == 5
    angles = np.arctan2(outline[:-1, 0] - 1.0, outline[:-1, 1] - 1.0)
    assert np.all(np.diff(angles) > 0)
    assert _closed_outline(square[:2]) is None
