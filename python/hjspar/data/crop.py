"""SPAR's image preprocessing: 192x144 camera frame -> 144x144 -> rows 68..110, a 42x144 crop.

The resize only changes the width (192 -> 144 columns), linearly, with pixel centres aligned as
OpenCV's ``INTER_LINEAR`` does (source column ``(j + 0.5) * 192 / 144 - 0.5``). Cropping the
rows first gives the same result with a quarter of the work.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["CROP_ROWS", "CROP_SHAPE", "FRAME_SHAPE", "spar_crop"]

FRAME_SHAPE = (144, 192, 3)  # the camera frame SPAR used (H, W, C)
RESIZED_WIDTH = 144
CROP_ROWS = slice(68, 110)
CROP_SHAPE = (CROP_ROWS.stop - CROP_ROWS.start, RESIZED_WIDTH, 3)  # (42, 144, 3)


@functools.cache
def _column_weights(source_width: int, target_width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    centre = (np.arange(target_width) + 0.5) * (source_width / target_width) - 0.5
    centre = np.clip(centre, 0.0, source_width - 1.0)
    left = np.floor(centre).astype(np.intp)
    right = np.minimum(left + 1, source_width - 1)
    weight = (centre - left).astype(np.float32)[:, None]
    return left, right, weight


def spar_crop(frames: np.ndarray) -> np.ndarray:
    """(..., 144, 192, 3) uint8 camera frames -> (..., 42, 144, 3) uint8 crops."""
    frames = np.asarray(frames)
    if frames.shape[-3:] != FRAME_SHAPE or frames.dtype != np.uint8:
        raise ValueError(
            f"frames: expected uint8 (..., {FRAME_SHAPE[0]}, {FRAME_SHAPE[1]}, 3) camera frames "
            f"(the env's default 192x144 camera), got {frames.dtype} {frames.shape}"
        )
    rows = frames[..., CROP_ROWS, :, :].astype(np.float32)
    left, right, weight = _column_weights(FRAME_SHAPE[1], RESIZED_WIDTH)
    mixed = rows[..., left, :] * (1.0 - weight) + rows[..., right, :] * weight
    return np.clip(np.rint(mixed), 0, 255).astype(np.uint8)
