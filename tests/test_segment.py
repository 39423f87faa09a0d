"""Segmentation on simple arrays: background, threshold, choice of the bead, flags."""

from __future__ import annotations

import numpy as np
import pytest

from sdt_pipeline.image.segment import (
    coarse_to_full,
    downsample,
    fit_background,
    saturation_level,
    segment_bead,
)

SHAPE = (480, 640)


def scene(blobs=(), *, noise=2.0, seed=0, gradient=30.0, streak_row=None):
    """Smooth uneven background plus disks (row, col, radius, height) and noise."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[: SHAPE[0], : SHAPE[1]].astype(float)
    img = 20 + gradient * (cols / SHAPE[1]) + 0.5 * gradient * ((rows / SHAPE[0]) - 0.5) ** 2
    for r0, c0, rad, h in blobs:
        d2 = ((rows - r0) ** 2 + (cols - c0) ** 2) / rad**2
        img += h * np.sqrt(np.clip(1 - d2, 0, None))
    if streak_row is not None:
        img += 60 * np.exp(-0.5 * ((rows - streak_row) / 2.0) ** 2)
    img += rng.normal(0, noise, SHAPE)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_downsample_and_coordinates():
    img = np.zeros((40, 60), np.uint8)
    img[8:12, 20:24] = 160  # one 4x4 block
    coarse, f = downsample(img, factor=4)
    assert f == 4 and coarse.shape == (10, 15) and coarse.dtype == np.float32
    i, j = np.unravel_index(np.argmax(coarse), coarse.shape)
    assert (i, j) == (2, 5) and coarse[i, j] == 160
    assert coarse_to_full(i, f) == pytest.approx(9.5)  # centre of rows 8..11


def test_background_fit_recovers_a_smooth_surface():
    rows, cols = np.mgrid[:100, :120].astype(float)
    truth = 10 + 0.2 * cols + 0.001 * (rows - 50) ** 2
    img = truth.copy()
    exclude = np.zeros(img.shape, bool)
    exclude[30:70, 40:80] = True
    img[exclude] += 100  # a bright object the fit must ignore
    bg, noise = fit_background(img.astype(np.float32), exclude)
    assert np.abs(bg - truth).max() < 1e-2
    assert noise < 1e-2


def test_finds_the_bead_on_uneven_background_and_ignores_dust():
    img = scene([(240, 300, 90, 150), (60, 80, 4, 120), (420, 600, 5, 120)])
    seg = segment_bead(img)
    assert seg.found and not seg.multiple and not seg.clipped
    assert seg.centroid_rc == pytest.approx((240, 300), abs=2)
    assert seg.peak == pytest.approx(150, rel=0.1)
    assert seg.noise == pytest.approx(2.0, rel=0.35)
    assert seg.snr > 30
    # the outline (15 % of the peak) sits close to the true edge of the disk
    area = seg.mask.sum() * seg.factor**2
    assert area == pytest.approx(np.pi * 90**2, rel=0.06)


def test_no_bead_in_noise():
    seg = segment_bead(scene([]))
    assert not seg.found and not seg.mask.any()


def test_two_similar_blobs_are_flagged_and_the_axis_decides():
    img = scene([(150, 200, 60, 140), (330, 450, 60, 140)])
    seg = segment_bead(img)
    assert seg.found and seg.multiple and seg.n_candidates == 2
    near = segment_bead(img, axis_line=((330.0, 0.0), 0.0))  # a horizontal axis at row 330
    assert near.centroid_rc == pytest.approx((330, 450), abs=2)
    weak = segment_bead(scene([(150, 200, 60, 140), (330, 450, 30, 60)]))
    assert weak.found and not weak.multiple
    assert weak.centroid_rc == pytest.approx((150, 200), abs=2)


def test_clipped_bead_and_wall_streak():
    seg = segment_bead(scene([(240, 20, 80, 150)]))
    assert seg.found and seg.clipped
    seg = segment_bead(scene([(240, 320, 70, 150)], streak_row=30), axis_horizontal=True)
    assert seg.found and seg.n_candidates == 1
    assert seg.centroid_rc == pytest.approx((240, 320), abs=2)


def test_orientation_of_an_elongated_blob():
    rows, cols = np.mgrid[: SHAPE[0], : SHAPE[1]].astype(float)
    ang = np.radians(10)  # major axis 10° from the columns, toward increasing row
    u = (cols - 320) * np.cos(ang) + (rows - 240) * np.sin(ang)
    v = -(cols - 320) * np.sin(ang) + (rows - 240) * np.cos(ang)
    img = 20 + 150 * np.sqrt(np.clip(1 - (u / 200) ** 2 - (v / 70) ** 2, 0, None))
    seg = segment_bead(img.astype(np.uint8))
    assert np.degrees(seg.orientation_rad) == pytest.approx(10, abs=1)
    assert seg.elongation > 5


@pytest.mark.parametrize(("top", "level"), [(200, 255), (255, 255), (3000, 4095), (65535, 65535)])
def test_saturation_level(top, level):
    assert saturation_level(top) == level
