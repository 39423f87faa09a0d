"""The edge model's offset calibrated on a recording's own edge profiles
(:mod:`sdt_pipeline.image.edge_offset`), against the known boundary of drawn beads: a
uniformly bright silhouette with a blur that has tails (the edge model puts its points px
outside: the calibration must say how far) and the model's own fluorescent path length (0)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from sdt_pipeline.image.edge_offset import ProfileSamples, edge_offset, side_samples
from sdt_pipeline.image.edges import fit_edges
from sdt_pipeline.image.segment import segment_bead

SHAPE, CENTRE, A_PX, B_PX = (420, 900), (210.3, 450.6), 330.0, 120.0  # semi-axes: along, across


def _bead(kind: str, rng) -> np.ndarray:
    """A bead (an ellipse on the image) drawn 4x supersampled, blurred, with noise, 16-bit
    (``saturated``: a path length 2.5 times as bright as the sensor's range, clipped)."""
    ss = 4
    r = (np.arange(SHAPE[0] * ss) + 0.5) / ss - 0.5 - CENTRE[0]
    c = (np.arange(SHAPE[1] * ss) + 0.5) / ss - 0.5 - CENTRE[1]
    q = 1 - (c[None, :] / A_PX) ** 2 - (r[:, None] / B_PX) ** 2
    fine = (q > 0).astype(float) if kind == "silhouette" else np.sqrt(np.clip(q, 0, None))
    img = fine.reshape(SHAPE[0], ss, SHAPE[1], ss).mean(axis=(1, 3))
    if kind == "silhouette":  # a spot with tails: a core and a wide part
        img = 0.7 * gaussian_filter(img, 1.0) + 0.3 * gaussian_filter(img, 2.5)
    else:
        img = gaussian_filter(img, 1.2)
    img = 0.06 + (2.0 if kind == "saturated" else 0.8) * img + rng.normal(0, 0.004, SHAPE)
    return np.round(np.clip(img, 0, 1) * 65535).astype(np.uint16)


def _true_side_offset(fit) -> float:
    """The mean distance (px, outward) of the side profiles' points from the ellipse."""
    pts, n = fit.boundary_px_rc, fit.normal_rc
    side = np.abs(n[:, 0]) >= math.cos(math.radians(15))
    y, x = pts[side, 0] - CENTRE[0], pts[side, 1] - CENTRE[1]
    return float(np.mean(np.abs(y) - B_PX * np.sqrt(np.clip(1 - (x / A_PX) ** 2, 0, None))))


@pytest.mark.parametrize("kind", ["silhouette", "path_length", "saturated"])
def test_the_calibrated_offset_is_the_points_distance_from_the_boundary(kind):
    rng = np.random.default_rng(3)
    parts, truth = [], []
    for _ in range(2):
        img = _bead(kind, rng)
        ceiling = 65535 if kind == "saturated" else None  # a clipped core: left out
        fit = fit_edges(img, segment_bead(img, axis_horizontal=True), saturation=ceiling)
        parts.append(side_samples(img, fit, 0.0))
        truth.append(_true_side_offset(fit))
    cal = edge_offset(ProfileSamples.combined(parts))
    assert cal is not None and cal.n_profiles >= 40
    true = float(np.mean(truth))
    if kind == "silhouette":
        assert true > 2.0  # the edge model's points lie px outside a silhouette
        assert abs(cal.offset_px - true) < min(0.3, cal.err_px)
    else:
        assert abs(true) < 0.05 and abs(cal.offset_px) < 0.05 and cal.saturation < 0.05


def test_a_region_of_interests_fit_samples_the_same_profiles_in_the_whole_frame():
    """frame_edges(fit=True) gives the fit in the frame's pixels (EdgeFit.moved): the profiles
    sampled from the whole frame are those of the region of interest."""
    img = _bead("path_length", np.random.default_rng(4))
    frame = np.zeros((SHAPE[0] + 60, SHAPE[1] + 90), img.dtype)
    frame[30 : 30 + SHAPE[0], 50 : 50 + SHAPE[1]] = img
    fit = fit_edges(img, segment_bead(img, axis_horizontal=True))
    moved = fit.moved((30, 50))
    local, whole = side_samples(img, fit, 0.0), side_samples(frame, moved, 0.0)
    assert np.array_equal(local.values, whole.values)
    assert np.array_equal(local.edge_px, whole.edge_px)
    assert np.allclose(moved.boundary_px_rc - fit.boundary_px_rc, np.array([30, 50]))
