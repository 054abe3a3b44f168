"""A twisty small circuit for tests: a hairpin (R12), tight esses (R14 to R20) and widths from
10 to 11 m, lapped counter-clockwise with corners both ways; 646 m round. The straights'
lengths were chosen so that the profile nearly closes by itself (the closure correction then
moves the end by under a metre).

    python -m hjspar.tracks.twisty -o track_data/twisty.csv
"""

from __future__ import annotations

import math

import numpy as np

from hjspar.tracks.profile import Section, build_circuit, main

START_HEADING_DEG = 0.0

# (length m, heading change deg (+ = left), tightest radius m, width m), in race direction.
_TABLE = (
    (62, 0, math.inf, 11.0),  # start straight
    (45, 90, 18, 11.0),  # left
    (44, 0, math.inf, 10.5),
    (40, -75, 15, 10.0),  # right
    (45, 120, 14, 10.0),  # left
    (124, 0, math.inf, 10.0),
    (50, 150, 12, 10.0),  # the hairpin (left)
    (40, -60, 20, 10.5),  # right
    (70, 45, 40, 11.0),  # fast left
    (76, 0, math.inf, 11.0),
    (50, 90, 20, 11.0),  # last corner (left)
)

SECTIONS: tuple[Section, ...] = tuple(
    Section(length=float(length), turn_deg=float(turn), min_radius=float(radius), width=width)
    for length, turn, radius, width in _TABLE
)


def points(spacing: float = 0.5) -> np.ndarray:
    """The circuit's rows (N, 4): x, y, w_right, w_left."""
    return build_circuit(SECTIONS, START_HEADING_DEG, spacing=spacing)


if __name__ == "__main__":
    main(None, "twisty", points, description=__doc__.split("\n\n")[0])
