"""Segmentation on simple arrays: background, threshold, choice of the bead, flags."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from sdt_pipeline.image.background import fit_background
from sdt_pipeline.image.polarity import coarse_residual, detect_polarity
from sdt_pipeline.image.segment import (
    OUTLINE_LEVEL,
    _outline_mask,
    box_ceiling,
    box_saturation,
    coarse_to_full,
    downsample,
    fill_holes,
    mask_moments,
    saturation_level,
    segment_bead,
    sensor_ceiling,
)
from sdt_pipeline.physics import MAD_TO_SIGMA, median, percentile, robust_sigma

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


def _bits(x) -> bytes:
    return np.asarray(x).tobytes()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_order_statistics_are_numpys_to_the_bit(dtype):
    rng = np.random.default_rng(3)
    for n in [1, 2, 3, 4, 5, 100, 101, 4324, 9167]:
        for x in (rng.normal(size=n), rng.integers(0, 5, size=n), rng.exponential(size=n)):
            x = x.astype(dtype)
            assert _bits(median(x)) == _bits(np.median(x)), n
            mad = MAD_TO_SIGMA * np.median(np.abs(x.astype(float) - np.median(x.astype(float))))
            assert robust_sigma(x) == float(mad)
            for q in (0.0, 5.0, 50.0, 99.0, 99.9, 100.0):
                assert percentile(x, q) == float(np.percentile(x, q)), (n, q)
    with_nan = np.array([1.0, np.nan, 2.0, 3.0], dtype)
    assert np.isnan(median(with_nan)) and np.isnan(percentile(with_nan, 99.0))
    grid = np.arange(12.0).reshape(3, 4)[:, ::-1]  # not 1-D, not contiguous: all the values
    assert median(grid) == np.median(grid) and percentile(grid, 30) == np.percentile(grid, 30)


def _outline_reference(resid, core):
    """The outline mask as first written: label the low level, keep the core's labels, fill."""
    low = resid > OUTLINE_LEVEL * float(np.percentile(resid[core], 99.0))
    _, labels = cv2.connectedComponents(low.astype(np.uint8), connectivity=8)
    keep = np.unique(labels[core])
    return fill_holes(np.isin(labels, keep[keep > 0]))


@pytest.mark.parametrize("core_level", [0.5, 0.1])  # core inside the low level, or not
def test_outline_mask_as_labelling_the_low_level(core_level):
    rng = np.random.default_rng(5)
    rows, cols = np.mgrid[:120, :160]
    for _ in range(10):
        r0, c0, rad = rng.uniform(30, 90), rng.uniform(30, 130), rng.uniform(8, 30)
        resid = np.clip(1 - ((rows - r0) ** 2 + (cols - c0) ** 2) / rad**2, 0, None)
        resid = (resid + rng.normal(0, 0.05, resid.shape)).astype(np.float32)
        resid[int(r0), int(c0)] = -1.0  # a hole to fill
        _, labels = cv2.connectedComponents((resid > core_level).astype(np.uint8), connectivity=8)
        core = labels == np.bincount(labels[labels > 0]).argmax()
        mask, _, (r_0, r_1, c_0, c_1) = _outline_mask(resid, np.flatnonzero(core))
        assert np.array_equal(mask, _outline_reference(resid, core))
        rr, cc = np.nonzero(mask)
        assert (r_0, r_1, c_0, c_1) == (rr.min(), rr.max() + 1, cc.min(), cc.max() + 1)


def test_mask_moments_are_opencvs():
    rng = np.random.default_rng(7)
    rows, cols = np.mgrid[:243, :325]
    for _ in range(20):
        r0, c0, a, b, th = *rng.uniform(60, 180, 2), *rng.uniform(5, 60, 2), rng.uniform(0, 3)
        u = (rows - r0) * np.cos(th) + (cols - c0) * np.sin(th)
        v = -(rows - r0) * np.sin(th) + (cols - c0) * np.cos(th)
        mask = (u / a) ** 2 + (v / b) ** 2 < 1
        m = cv2.moments(mask.astype(np.uint8), binaryImage=True)
        mu20, mu02, mu11 = (m[k] / m["m00"] for k in ("mu20", "mu02", "mu11"))
        spread = np.sqrt(((mu20 - mu02) / 2) ** 2 + mu11**2)
        elong = ((mu20 + mu02) / 2 + spread) / max((mu20 + mu02) / 2 - spread, 1e-12)
        centroid = tuple(float(coarse_to_full(m[k] / m["m00"], 8)) for k in ("m01", "m10"))
        orient = float(0.5 * np.arctan2(2 * mu11, mu20 - mu02))
        assert mask_moments(mask, 8) == (centroid, orient, float(elong))
        assert mask_moments(mask.astype(np.uint8) * 255, 8) == (centroid, orient, float(elong))


def test_segmentation_from_a_given_coarse_image():
    img = scene([(240, 300, 90, 150), (60, 80, 4, 120)])
    coarse = downsample(img)
    kept = coarse[0].copy()
    seg = segment_bead(img, coarse=coarse)
    assert np.array_equal(coarse[0], kept)  # not modified
    ref = segment_bead(img)
    for field in dataclasses.fields(ref):
        assert _bits(getattr(seg, field.name)) == _bits(getattr(ref, field.name)), field.name
    res = coarse_residual(img, coarse=coarse)
    assert res.coarse is coarse[0] and _bits(res.resid) == _bits(coarse_residual(img).resid)
    assert detect_polarity(img, coarse=coarse) == detect_polarity(img)
    with pytest.raises(ValueError, match="block size"):
        segment_bead(img, factor=coarse[1] + 1, coarse=coarse)
    with pytest.raises(ValueError, match="frame"):
        segment_bead(img[:-40], coarse=coarse)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_box_saturation_counts_every_other_pixel_of_the_box(dtype):
    img = scene([(240, 300, 90, 150)]).astype(dtype) * (1 if dtype == np.uint8 else 16)
    seg = segment_bead(img)
    rr, cc = np.nonzero(seg.mask)
    f = seg.factor
    box = (slice(rr.min() * f, (rr.max() + 1) * f, 2), slice(cc.min() * f, (cc.max() + 1) * f, 2))
    top = np.iinfo(dtype).max if dtype == np.uint8 else 4095
    assert box_saturation(img, seg) == (saturation_level(img[box].max()), 0)
    img[box[0].start + 1, box[1].start : box[1].stop] = top  # an odd row: not sampled
    assert box_saturation(img, seg) == (saturation_level(img[box].max()), 0)
    img[box[0].start + 2, box[1].start + 1 : box[1].start + 40] = top  # 39 columns, 19 sampled
    ceiling, n_saturated = box_saturation(img, seg)
    assert (ceiling, n_saturated) == (top, 19)
    assert box_ceiling(img, seg) == ceiling == sensor_ceiling(img[box])
