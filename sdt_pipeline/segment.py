"""Compatibility module: the segmentation now lives in :mod:`sdt_pipeline.image.segment`.

This module keeps the import path ``sdt_pipeline.segment`` working.
"""

from sdt_pipeline.image.segment import (
    OUTLINE_LEVEL,
    Segmentation,
    coarse_to_full,
    downsample,
    fit_background,
    saturation_level,
    segment_bead,
)

__all__ = [
    "OUTLINE_LEVEL",
    "Segmentation",
    "coarse_to_full",
    "downsample",
    "fit_background",
    "saturation_level",
    "segment_bead",
]
