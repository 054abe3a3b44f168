"""Small synthetic tracks for the simulator tests (built from points, no bundled data needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

STRAIGHT = 200.0  # m, each straight of the test oval
RADIUS = 40.0  # m, its turns
HALF_WIDTH = 6.0  # m each side of the centreline


def oval_points(spacing: float = 1.0) -> np.ndarray:
    """A counter-clockwise oval (x, y, w_right, w_left): straights along y = -R and y = +R."""
    rows: list[tuple[float, float]] = []
    rows += [(x, -RADIUS) for x in np.arange(0.0, STRAIGHT, spacing)]
    rows += [
        (STRAIGHT + RADIUS * np.cos(a), RADIUS * np.sin(a))
        for a in np.arange(-np.pi / 2, np.pi / 2, spacing / RADIUS)
    ]
    rows += [(x, RADIUS) for x in np.arange(STRAIGHT, 0.0, -spacing)]
    rows += [
        (RADIUS * np.cos(a), RADIUS * np.sin(a))
        for a in np.arange(np.pi / 2, 3 * np.pi / 2, spacing / RADIUS)
    ]
    xy = np.array(rows)
    widths = np.full((len(xy), 2), HALF_WIDTH)
    return np.hstack([xy, widths])


def write_oval_csv(path: Path) -> Path:
    pts = oval_points()
    with path.open("w") as f:
        f.write("# x_m,y_m,w_tr_right_m,w_tr_left_m\n")
        for x, y, wr, wl in pts:
            f.write(f"{x:.6f},{y:.6f},{wr:.3f},{wl:.3f}\n")
    return path
