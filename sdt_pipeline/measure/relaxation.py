"""How the shape approaches its new value after a step of speed, and a run's per-frame columns.

After a speed step an immiscible drop relaxes to its new shape exponentially, with a time set by
the viscosities, its size and Γ (docs/run.md); an elastic bead lags the step too. For the frames
of a run's segment at its speed (``t ≥`` its first log sample at the speed, ``t0``),
:func:`fit_relaxation` fits ``y(t) = y∞ + A exp(−(t − t0) / τ)`` to the aspect ratio (d of a
bead, L/D of a drop) by least squares: ``y∞`` and ``A`` linear, ``τ`` by a search over a
logarithmic grid refined by golden sections; ``τ``'s error from the curvature of the sum of
squares (its residual variance as the noise). When the amplitude is not significant (below
:data:`RELAX_MIN_Z` times its error) no relaxation is seen; a ``τ`` at the grid's lower end is
faster than the frames show, at its upper end the shape did not settle in the segment; when the
residuals exceed :data:`NOT_EXPONENTIAL_RATIO` times the frame noise (from second differences,
which a smooth relaxation hardly raises) the approach is not exponential. ``τ`` is still given
in the last case, with its note.

The shape has settled once the fitted remaining change ``|A| exp(−(t − t0)/τ)`` is within
``max(SETTLE_REL × |y∞|, SETTLE_NSIGMA × noise, SETTLE_STEP × |A|)`` (the last: 1 % of the
step, reached after ``ln(100) τ ≈ 4.6 τ``). :func:`run_frame_columns` gives a segment's frames
their log time, the logged rpm and temperature and the segment number; where the relaxation
was fitted, the usable frames from then on are ``steady`` (the shape decides, as it is the
shape that relaxes: a drop's Γ, whose relative change is several times that of L/D at small
deformations, would settle later for the same shape), else the recording's own rule holds;
never before ``t0``. A drop's segment whose shape approached its new value exponentially and
settled counts as equilibrated (its shape no longer changes; the tension's drift test would
read the approach's last 1 % as a drift), one whose shape did not settle does not; one whose
shape does not change over its frames (no relaxation seen) is at its value: steady and
equilibrated. A segment whose step precedes the video is judged the same way, from the tail of
the approach its frames show (:func:`segment_relaxation`; its τ is not reported).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sdt_pipeline._lazy import lazy_module
from sdt_pipeline.physics import robust_sigma
from sdt_pipeline.recordings import Recording

pd = lazy_module("pandas")  # imported when first used: sdt_pipeline._lazy

__all__ = [
    "NOT_EXPONENTIAL_RATIO",
    "RELAX_MIN_Z",
    "RUN_FRAME_COLUMNS",
    "SETTLE_NSIGMA",
    "SETTLE_REL",
    "SETTLE_STEP",
    "UNSEEN_STEP_NOTE",
    "Relaxation",
    "fit_relaxation",
    "run_frame_columns",
    "segment_relaxation",
]

RELAX_MIN_Z = 5.0
NOT_EXPONENTIAL_RATIO = 2.5
SETTLE_REL, SETTLE_NSIGMA, SETTLE_STEP = 2e-3, 2.0, 0.01
#: Columns a run's frames get (beside the recording's own).
RUN_FRAME_COLUMNS = ["segment", "time_s", "rpm_log", "temperature_C"]
#: The relaxation note of a segment whose step precedes the video.
UNSEEN_STEP_NOTE = "the step into it is not in the video"
_GRID = 96
_MIN_POINTS = 6


@dataclass(frozen=True)
class Relaxation:
    """The exponential approach of one segment (see the module docstring).

    Attributes
    ----------
    tau_s, tau_err_s : float
        Relaxation time and its 1-sigma error (nan when none is measured).
    amplitude, final : float
        ``A`` and ``y∞`` (nan when not fitted).
    settle_s : float
        Time after ``t0`` from which the shape counts as settled (0: from the start).
    noise : float
        The frames' noise of ``y`` (second differences).
    note : str
        Why no ``τ``, or what is wrong with it ("" when it is a good exponential).
    exponential : bool or None
        Set for a step before the video: its tail's fit was a good exponential that settled
        (None: read it from ``note``).
    fit_tau_s, fit_tau_err_s, amplitude_err : float
        The fitted approach's τ and its error (also where ``tau_s`` is not reported: a step
        before the video) and ``A``'s 1-sigma error (nan when not fitted).
    """

    tau_s: float
    tau_err_s: float
    amplitude: float
    final: float
    settle_s: float
    noise: float
    note: str = ""
    exponential: bool | None = None
    fit_tau_s: float = math.nan
    fit_tau_err_s: float = math.nan
    amplitude_err: float = math.nan

    @property
    def good(self) -> bool:
        """A good exponential approach that settled in the segment."""
        return self.note == "" if self.exponential is None else self.exponential

    def remaining(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fitted approach's remaining change ``A exp(−t/τ)`` at ``time_s`` after the step,
        and its 1-sigma error (from ``A``'s and τ's); zeros unless :attr:`good`."""
        t = np.asarray(time_s, float)
        if not (self.good and math.isfinite(self.amplitude) and math.isfinite(self.fit_tau_s)):
            return np.zeros_like(t), np.zeros_like(t)
        tau = self.fit_tau_s
        off = self.amplitude * np.exp(-t / tau)
        rel_a = self.amplitude_err / abs(self.amplitude) if self.amplitude else 0.0
        rel_tau = self.fit_tau_err_s / tau if math.isfinite(self.fit_tau_err_s) else 0.0
        return off, np.abs(off) * np.hypot(rel_a, t / tau * rel_tau)

    @property
    def flat(self) -> bool:
        """No change of the shape seen over the segment's frames (it is at its value)."""
        return self.note.endswith("no relaxation seen")


def _linear(t: np.ndarray, y: np.ndarray, tau: float) -> tuple[float, float, float]:
    """``(y∞, A, sum of squares)`` of the best line in ``exp(−t/τ)``."""
    x = np.exp(-t / tau)
    design = np.column_stack([np.ones_like(x), x])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    resid = y - design @ coef
    return float(coef[0]), float(coef[1]), float(resid @ resid)


def _golden(t, y, lo: float, hi: float, steps: int = 40) -> float:
    """The ln τ in ``[lo, hi]`` of least squares (golden sections)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    for _ in range(steps):
        c, d = b - g * (b - a), a + g * (b - a)
        if _linear(t, y, math.exp(c))[2] < _linear(t, y, math.exp(d))[2]:
            b = d
        else:
            a = c
    return 0.5 * (a + b)


def _noise(y: np.ndarray) -> float:
    return robust_sigma(np.diff(y, 2)) / math.sqrt(6.0) if y.size > 3 else math.nan


def fit_relaxation(time_s: np.ndarray, value: np.ndarray, *, frame_interval_s: float) -> Relaxation:
    """Fit ``y∞ + A exp(−t/τ)`` to ``value`` at ``time_s`` (from the step's ``t0 = 0``).

    Parameters
    ----------
    time_s : ndarray
        Times after the segment's first sample at its speed (≥ 0), finite.
    value : ndarray
        The aspect ratio at those times, finite.
    frame_interval_s : float
        ``1 / fps`` (the shortest τ the frames can show is a fraction of it).

    Returns
    -------
    Relaxation
    """
    t, y = np.asarray(time_s, float), np.asarray(value, float)
    noise = _noise(y)
    nan = math.nan
    if t.size < _MIN_POINTS or np.ptp(t) <= 0:
        return Relaxation(nan, nan, nan, nan, 0.0, noise, f"{t.size} frames: too few to fit")
    span = float(np.ptp(t))
    grid = np.linspace(math.log(frame_interval_s / 4.0), math.log(2.0 * span), _GRID)
    ss = np.array([_linear(t, y, math.exp(g))[2] for g in grid])
    k = int(np.argmin(ss))
    log_tau = _golden(t, y, grid[max(k - 1, 0)], grid[min(k + 1, _GRID - 1)])
    tau = math.exp(log_tau)
    final, amp, ss_min = _linear(t, y, tau)
    dof = t.size - 3
    var = ss_min / dof if dof > 0 else nan
    h = 1e-3 * tau
    curv = (_linear(t, y, tau + h)[2] - 2 * ss_min + _linear(t, y, tau - h)[2]) / h**2
    tau_err = math.sqrt(2.0 * var / curv) if curv > 0 and var > 0 else nan
    x = np.exp(-t / tau)
    amp_err = math.sqrt(var / max(float(np.sum((x - x.mean()) ** 2)), 1e-300))
    floor = max(
        SETTLE_REL * abs(final),
        SETTLE_NSIGMA * (noise if noise == noise else 0.0),
        SETTLE_STEP * abs(amp),
    )
    settle = tau * math.log(abs(amp) / floor) if abs(amp) > floor > 0 else 0.0
    if not abs(amp) > RELAX_MIN_Z * amp_err:
        return Relaxation(nan, nan, nan, final, 0.0, noise, "no relaxation seen")
    fitted = {"fit_tau_s": tau, "fit_tau_err_s": tau_err, "amplitude_err": amp_err}
    if k == 0:
        note = f"faster than the frames show (τ < {frame_interval_s / 2:.2g} s)"
        return Relaxation(nan, nan, amp, final, settle, noise, note, **fitted)
    if k == _GRID - 1 or tau > span:
        note = "not settled in the segment"
        return Relaxation(tau, tau_err, amp, final, settle, noise, note, **fitted)
    note = ""
    if noise > 0 and math.sqrt(var) > NOT_EXPONENTIAL_RATIO * noise:
        note = f"not exponential (residuals {math.sqrt(var) / noise:.2g} times the frame noise)"
    return Relaxation(tau, tau_err, amp, final, settle, noise, note, **fitted)


def segment_relaxation(frames: pd.DataFrame, recording: Recording) -> Relaxation | None:
    """The relaxation of one run segment's frames (None: not a run, or the step into it is not
    in the video)."""
    piece = recording.run
    if piece is None:
        return None
    t = piece.times_s(frames["frame"].to_numpy(float)) - piece.segment.start_s
    y = frames["aspect_ratio"].to_numpy(float)
    good = frames["usable"].to_numpy(bool) & np.isfinite(y) & (t >= 0)
    relax = fit_relaxation(t[good], y[good], frame_interval_s=1.0 / piece.fps)
    if piece.step_seen:
        return relax
    # the step precedes the video: the approach's tail is fitted from what is seen (it decides
    # when the frames are steady), but τ is not measured (its start is not seen)
    note = UNSEEN_STEP_NOTE + (f"; {relax.note}" if relax.note else "")
    good = relax.good
    return replace(relax, tau_s=math.nan, tau_err_s=math.nan, note=note, exponential=good)


def run_frame_columns(frames: pd.DataFrame, recording: Recording) -> pd.DataFrame:
    """A run segment's frame table with :data:`RUN_FRAME_COLUMNS` and ``steady`` only once
    the shape settled after the step (the module docstring); other recordings unchanged."""
    piece = recording.run
    if piece is None or frames.empty:
        return frames
    t = piece.times_s(frames["frame"].to_numpy(float))
    out = frames.assign(
        segment=piece.segment.index,
        time_s=t,
        rpm_log=piece.log.rpm_at(t),
        temperature_C=piece.log.temperature_at(t),
    )
    relax = segment_relaxation(out, recording)
    after = t >= piece.segment.start_s
    if relax is not None and math.isfinite(relax.amplitude):
        settled = t >= piece.segment.start_s + relax.settle_s
        out["steady"] = out["usable"].to_numpy(bool) & settled
        if "equilibrated" in out.columns and not relax.note.endswith("not settled in the segment"):
            # a drop: a good exponential approach that settled is the equilibrium; else its
            # tension's plateau rule decides
            out["equilibrated"] = out["equilibrated"].to_numpy(bool) | relax.good
        elif "equilibrated" in out.columns:
            out["equilibrated"] = False
    elif relax is not None and relax.flat:
        # the shape does not change over the segment: every usable frame at its speed is steady
        out["steady"] = out["usable"].to_numpy(bool) & after
        if "equilibrated" in out.columns:
            out["equilibrated"] = True
    else:
        out["steady"] = out["steady"].to_numpy(bool) & after
    return out
