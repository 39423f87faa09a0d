"""The edge model's offset on a recording's optics, calibrated on its own edge profiles.

The edge model (:mod:`sdt_pipeline.image.edges`: a blurred square-root path length) describes
a uniformly fluorescent bead. On edges it does not describe (a uniformly bright silhouette, a
saturating emitter, a stained shell) its fitted edge ``e`` lies 2.7-4.2 px outside the
boundary, and one speed's outline hardly tells such a common offset from beta (the contour
fit's Gamma then comes out high: docs/contour.md). The profiles themselves tell it: across
the bead's sides, where the edge is straight and runs along the pixel grid, the profiles
(aligned on their fitted ``e``, scaled by their fitted ``B, A``) are fitted together
(:func:`edge_offset`) by a family of edges wider than the model's::

    f(w) = (1 - exp(-k s(w))) / k,     s(w) = sqrt(w (2 rho - w) / (2 rho))

(``w`` inward from the boundary; ``k = 0``: the model's own path length; ``k`` large: a
uniformly bright silhouette; between: a saturating emitter), blurred by a mixture of two
Gaussians (a spot with tails: a defocus disk, a Moffat spot) and the pixel, each profile with
its own background and brightness. The same pooled fit with the model's edge (``k = 0``, one
Gaussian) is the reference, so the quadrature's own error cancels: the difference of the two
boundaries is how far the edge points lie outside the boundary the family finds.

Measured against the truth (tools/contour_hidden.py's stand-ins through sdt-analyze, 4
frames; the true mean offset of the same side points from the DOLFINx outline): silhouettes
3.55 and 3.53 px (true 3.68, 3.70), a saturating emitter 2.92 (2.88), a stained shell with
gamma 0.6 on 8 bits 3.35 (3.87: 1.0 of its stated error); sdt-synth's renders (the model's own
edge; 16-bit, MJPG, 8-bit, PSF 2.5-4 um, binning 1-2) -0.00-0.01 (0.00-0.01). The error stated
(:data:`CALIBRATION_REL_ERR`, :data:`CALIBRATION_FLOOR_PX`) covers these.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from sdt_pipeline.image.edges import PROFILE_IN_MAX_PX, PROFILE_IN_MIN_PX, PROFILE_OUT_PX, EdgeFit

__all__ = [
    "CALIBRATION_FLOOR_PX",
    "CALIBRATION_REL_ERR",
    "EdgeOffset",
    "ProfileSamples",
    "edge_offset",
    "side_samples",
]

#: A side profile's normal is within this of the across-axis direction (deg): the edge there
#: is nearly straight and, with the axis along the grid, along a pixel row or column.
SIDE_DEG = 15.0
#: Fewest side profiles (over the frames) for a calibration, and the most fitted (spread
#: evenly: the pooled fit's cost is linear in them).
MIN_PROFILES, MAX_PROFILES = 40, 160
#: The calibration's 1-sigma error: a floor and a part relative to the offset (the family is
#: not every edge: 0.55 px short, 14 %, on the stained shell above).
CALIBRATION_FLOOR_PX, CALIBRATION_REL_ERR = 0.1, 0.15
#: The profile model is tabulated on this grid of the inward distance (px) and integrated
#: with this many Gauss-Legendre nodes over the blur (in sqrt(w): smooth at the boundary).
_GRID_STEP_PX, _GRID_HALF_PX, _NODES = 0.05, 48.0, 24
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_NODES)


@dataclass(frozen=True, eq=False)
class ProfileSamples:
    """Side profiles of one or more frames, ready for :func:`edge_offset`.

    Attributes
    ----------
    values, weights : ndarray, shape (M, L)
        Each profile's samples as ``(I - B) / A`` of its edge fit, and 1 where a sample is
        data (0: off the frame or inside the profile's window).
    edge_px : ndarray, shape (M,)
        The fitted edge ``e`` along the profile (px from its base, outward).
    rho_px : ndarray, shape (M,)
        The model's half chord along the profile.
    """

    values: np.ndarray
    weights: np.ndarray
    edge_px: np.ndarray
    rho_px: np.ndarray

    @staticmethod
    def combined(parts: Sequence[ProfileSamples | None]) -> ProfileSamples | None:
        """The samples of several frames together (None when there are none)."""
        parts = [p for p in parts if p is not None and len(p.edge_px)]
        if not parts:
            return None
        return ProfileSamples(*(np.concatenate([getattr(p, k) for p in parts]) for k in _FIELDS))


_FIELDS = ("values", "weights", "edge_px", "rho_px")
_T = np.arange(-PROFILE_IN_MAX_PX, PROFILE_OUT_PX + 1, dtype=float)


@dataclass(frozen=True)
class EdgeOffset:
    """The edge points' offset outward of the boundary (:func:`edge_offset`).

    Attributes
    ----------
    offset_px, err_px : float
        The offset (px, outward positive) and its 1-sigma error.
    saturation : float
        The family's ``k`` (0: the model's own edge).
    n_profiles : int
    rms_model, rms_family : float
        The pooled fits' rms residuals (of ``A``): the model's edge against the family's.
    """

    offset_px: float
    err_px: float
    saturation: float
    n_profiles: int
    rms_model: float
    rms_family: float


def side_samples(image: np.ndarray, fit: EdgeFit, axis_angle_rad: float) -> ProfileSamples | None:
    """The kept profiles of ``fit`` across the bead's sides (normal within :data:`SIDE_DEG`
    of the across-axis direction), sampled from ``image`` (the 2-D frame the fit was made
    on, in the fit's pixels) as the edge fit sampled them (its saturated samples left out);
    None without profiles."""
    prof = fit.profiles
    if prof is None or prof.rho_px is None or np.ndim(image) != 2:
        return None
    kept = np.flatnonzero(prof.kept)
    across = np.array([-math.cos(axis_angle_rad), math.sin(axis_angle_rad)])
    side = np.abs(fit.normal_rc @ across) >= math.cos(math.radians(SIDE_DEG))
    idx = kept[side]
    if idx.size == 0:
        return None
    base, step = prof.base_rc[idx], prof.direction_rc[idx]
    rows = base[:, :1] + step[:, :1] * _T.astype(int)[None, :]
    cols = base[:, 1:] + step[:, 1:] * _T.astype(int)[None, :]
    rho = prof.rho_px[idx].astype(float)
    w_in = np.clip(rho / 2.0, PROFILE_IN_MIN_PX, PROFILE_IN_MAX_PX)
    inside = (rows >= 0) & (rows < image.shape[0]) & (cols >= 0) & (cols < image.shape[1])
    weights = (inside & (_T[None, :] >= -w_in[:, None])).astype(float)
    vals = image[np.clip(rows, 0, image.shape[0] - 1), np.clip(cols, 0, image.shape[1] - 1)]
    if fit.saturation is not None:  # left out as the edge fit left them out
        weights[vals >= fit.saturation] = 0.0
    B, A = prof.params[idx, 0].astype(float), prof.params[idx, 1].astype(float)
    values = (vals.astype(float) - B[:, None]) / A[:, None] * weights
    return ProfileSamples(values, weights, prof.params[idx, 2].astype(float), rho)


def _blurred(sigma: float, k: float, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """The family's edge blurred by a Gaussian ``sigma`` and the pixel, on the grid of the
    inward distance ``u`` (px): ``(u, value)``."""
    u = np.arange(-_GRID_HALF_PX, _GRID_HALF_PX + _GRID_STEP_PX / 2, _GRID_STEP_PX)
    s_eff = math.sqrt(sigma * sigma + 1.0 / 12.0)
    lo = np.sqrt(np.clip(u - 7 * s_eff, 0, None))[:, None]
    hi = np.sqrt(np.clip(u + 7 * s_eff, 0, None))[:, None]
    q = 0.5 * (hi - lo) * _GL_X + 0.5 * (hi + lo)
    w = q * q
    s = np.sqrt(np.clip(w * (2 * rho - w), 0, None) / (2 * rho))
    f = s if k < 1e-9 else -np.expm1(-k * s) / k
    dens = np.exp(-0.5 * ((u[:, None] - w) / s_eff) ** 2) / (s_eff * math.sqrt(2 * math.pi))
    return u, (f * dens * 2 * q * _GL_W).sum(axis=1) * 0.5 * (hi - lo)[:, 0]


def _model(p: np.ndarray, family: bool, rho: float):
    """The pooled fit's profile as a function of the inward distance from its boundary."""
    sigma = math.exp(p[1])
    if not family:
        u, h = _blurred(sigma, 0.0, rho)
        return u, h
    k, w = p[2] ** 2, 1.0 / (1.0 + math.exp(-p[3]))
    u, h1 = _blurred(sigma, k, rho)
    _, h2 = _blurred(sigma + math.exp(p[4]), k, rho)
    return u, (1 - w) * h1 + w * h2


def _residuals(p, samples: ProfileSamples, family: bool, rho: float) -> np.ndarray:
    """Every sample's residual, each profile's background and brightness solved for."""
    u_grid, h_grid = _model(p, family, rho)
    u = (samples.edge_px - p[0])[:, None] - _T[None, :]
    W, V = samples.weights, samples.values
    h = np.interp(u, u_grid, h_grid) * W
    sw = np.maximum(W.sum(axis=1), 1.0)
    hc = (h - (h.sum(axis=1) / sw)[:, None]) * W
    vc = (V - (V.sum(axis=1) / sw)[:, None]) * W
    amp = (hc * vc).sum(axis=1) / np.maximum((hc * hc).sum(axis=1), 1e-12)
    return (vc - amp[:, None] * hc).ravel()


#: Starts of the pooled fits: the model's (boundary shift, ln sigma) and the family's (shift,
#: ln sigma1, sqrt k, logit of the wide Gaussian's weight, ln of its extra width), from two
#: shifts (a silhouette's optimum lies px away from the model's edge).
_START_MODEL = (0.0, 0.0)
_STARTS_FAMILY = ((0.5, 0.0, 0.3, -1.5, 0.5), (3.0, 0.0, 1.5, -1.5, 0.5))


def edge_offset(samples: ProfileSamples | None) -> EdgeOffset | None:
    """The offset of the edge model's points outward of the boundary on these optics (see
    the module docstring); None with fewer than :data:`MIN_PROFILES` side profiles."""
    if samples is None or len(samples.edge_px) < MIN_PROFILES:
        return None
    n = len(samples.edge_px)
    if n > MAX_PROFILES:
        pick = np.unique(np.linspace(0, n - 1, MAX_PROFILES).round().astype(int))
        samples = ProfileSamples(*(getattr(samples, k)[pick] for k in _FIELDS))
    rho = float(np.median(samples.rho_px))
    ref = least_squares(_residuals, _START_MODEL, args=(samples, False, rho))
    fam = min(
        (least_squares(_residuals, s, args=(samples, True, rho)) for s in _STARTS_FAMILY),
        key=lambda sol: sol.cost,
    )
    offset = float(fam.x[0] - ref.x[0])
    npts = max(float(samples.weights.sum()), 1.0)
    return EdgeOffset(
        offset_px=offset,
        err_px=math.hypot(CALIBRATION_FLOOR_PX, CALIBRATION_REL_ERR * offset),
        saturation=float(fam.x[2] ** 2),
        n_profiles=len(samples.edge_px),
        rms_model=math.sqrt(2 * ref.cost / npts),
        rms_family=math.sqrt(2 * fam.cost / npts),
    )
