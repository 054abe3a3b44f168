"""Episode videos for people: frames from ``env.render()`` to an animated GIF.

Pillow comes with matplotlib, so no video codec is needed. Written atomically.

    env = gymnasium.make("hjspar/Thruxton-v0", render_mode="rgb_array")
    frames = [env.render()]  # after reset, then after every step
    save_gif(frames, "lap.gif", fps=10)
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from hjspar._atomic import atomic_write

__all__ = ["save_gif"]


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike[str], fps: float = 10.0) -> None:
    """Writes RGB frames (each (H, W, 3) uint8, all the same size) as a looping animated GIF."""
    from PIL import Image

    if len(frames) == 0:
        raise ValueError("frames: need at least one frame")
    if not fps > 0:
        raise ValueError(f"fps: expected a positive frame rate, got {fps}")
    shape = np.asarray(frames[0]).shape
    images = []
    for i, frame in enumerate(frames):
        arr = np.asarray(frame)
        if arr.shape != shape or arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
            raise ValueError(
                f"frames[{i}]: expected a uint8 array of shape {shape} (H, W, 3), got {arr.dtype} {arr.shape}"
            )
        images.append(Image.fromarray(arr))
    with atomic_write(path, "wb") as f:
        images[0].save(
            f,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=round(1000 / fps),
            loop=0,
        )
