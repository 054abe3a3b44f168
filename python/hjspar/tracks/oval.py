"""A small oval for fast tests: two 50 m straights joined by two 180-degree left-handers of radius
28 m (with 12 m curvature ramps), 12 m wide, lapped counter-clockwise; 300 m round.

    python -m hjspar.tracks.oval -o track_data/oval.csv
"""

from __future__ import annotations

import math

import numpy as np

from hjspar.tracks.profile import Section, build_circuit, main

START_HEADING_DEG = 0.0
WIDTH = 12.0
RADIUS = 28.0

SECTIONS: tuple[Section, ...] = (
    Section(length=50.0, turn_deg=0.0, min_radius=math.inf, width=WIDTH),
    Section(length=100.0, turn_deg=180.0, min_radius=RADIUS, width=WIDTH),
    Section(length=50.0, turn_deg=0.0, min_radius=math.inf, width=WIDTH),
    Section(length=100.0, turn_deg=180.0, min_radius=RADIUS, width=WIDTH),
)


def points(spacing: float = 0.5) -> np.ndarray:
    """The oval's rows (N, 4): x, y, w_right, w_left."""
    return build_circuit(SECTIONS, START_HEADING_DEG, spacing=spacing)


if __name__ == "__main__":
    main(None, "oval", points, description=__doc__.split("\n\n")[0])
