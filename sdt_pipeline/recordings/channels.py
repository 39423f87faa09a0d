"""Which signal of a colour frame the measurement uses: one channel, or a JPEG's luma.

A colour recording is reduced to the channel that carries the fluorescence
(:func:`fluorescence_channel`: the largest spread between background and bright pixels,
chosen once per recording on its first frame), not to a grey average.

A JPEG image (an MJPG video's packet, a frame of a JPEG folder) stores its luma
``Y = 0.299 R + 0.587 G + 0.114 B`` at full resolution and its chroma at half resolution
(4:2:0, 4:2:2): libjpeg-turbo decodes the luma alone (``cv2.IMREAD_GRAYSCALE``) in about
half the time of a colour decode (no chroma upsampling, no colour conversion: 5.9 against
10.3 ms for a 2600x1950 frame), and the measurement then skips taking the channel out. The
luma is used where it carries the signal (:func:`luma_carries`): it keeps at least
:data:`LUMA_MIN_SPREAD` of the fluorescence channel's background-to-bright spread, as for a
green dye (0.587 of a signal in green alone, more with its weaker copies in red and blue),
white or backlit light (all of it), a grey recording; a red dye (0.299) or a blue one (0.114)
keeps the channel, decoded in colour. The rule decides on the recording's first frame, so
every frame of a recording (and every range of its frames) is decoded the same way.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LUMA_MIN_SPREAD", "fluorescence_channel", "luma_carries", "signal_spreads"]

#: The luma is the signal when its background-to-bright spread is at least this fraction of
#: the fluorescence channel's (checked against the renders' truth: benchmarks/bench_decode.py).
LUMA_MIN_SPREAD = 0.5
# Percentiles of a channel giving its background level and its bright (bead) level.
_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT = 50.0, 99.5
# A subsample of about this many rows and columns is enough to rank the channels.
_RANK_SIDE_PX = 256


def signal_spreads(image: np.ndarray) -> np.ndarray:
    """Background-to-bright spread of each channel of ``image`` (one value for a 2-D image),
    on a subsample."""
    step = max(1, min(image.shape[:2]) // _RANK_SIDE_PX)
    channels = image.shape[2] if image.ndim == 3 else 1
    sub = image[::step, ::step].reshape(-1, channels).astype(np.float32)
    lo, hi = np.percentile(sub, [_CHANNEL_LOW_PCT, _CHANNEL_HIGH_PCT], axis=0)
    return hi - lo


def fluorescence_channel(frame: np.ndarray) -> int:
    """Index of the channel with the largest background-to-bright spread."""
    return int(np.argmax(signal_spreads(frame)))


def luma_carries(colour: np.ndarray, luma: np.ndarray) -> bool:
    """Whether a JPEG's luma carries the signal of its colour decode (the module docstring).

    Parameters
    ----------
    colour : ndarray
        The image decoded in colour, ``(row, col, 3)`` (any channel order).
    luma : ndarray
        The same image's luma, ``(row, col)``, as libjpeg decodes it.
    """
    if colour.ndim != 3:
        return True  # a grey image is its luma
    channel = float(signal_spreads(colour[:, :, :3]).max())
    return float(signal_spreads(luma)[0]) >= LUMA_MIN_SPREAD * channel
