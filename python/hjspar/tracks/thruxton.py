"""Thruxton, drawn from the section figures of shared/L2R_TASK.md ("Thruxton's shape").

The figures were measured from L2R's Thruxton map: 33 sections in race direction, each with its
length, heading change and tightest radius (curvature smoothed over 15 m) and its mean width.
This module turns them into a curvature profile (see :mod:`hjspar.tracks.profile`), integrates it
from heading 115 deg, closes the loop and writes 0.5 m-spaced rows:

    python -m hjspar.tracks.thruxton -o track_data/thruxton.csv

The table's heading changes add up to -355 deg, not -360, and the uncorrected profile ends 59 m from
its start: the closure correction spreads both over the whole lap, changing the curvature by at
most 1.0e-4 1/m (the bend of a 9.6 km radius), so no corner changes visibly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hjspar.tracks.profile import Section, build_circuit, main

#: Heading at s = 0 (math convention), as L2R's map has it.
START_HEADING_DEG = 115.0

# (length m, heading change deg (- = right), tightest radius m, mean width m), in race direction.
_TABLE = (
    (117, -14, 202, 14.0),
    (130, -53, 97, 14.1),
    (39, -6, 256, 14.2),
    (27, -8, 150, 13.9),
    (101, 13, 207, 13.9),
    (21, 6, 168, 14.1),
    (214, 30, 205, 14.0),
    (88, -83, 21, 14.1),  # Campbell (the Complex): right, R21
    (62, 1, 266, 14.5),
    (39, 58, 21, 14.4),  # Cobb: left, R21
    (93, -0, 261, 14.6),
    (39, -43, 29, 14.4),  # Segrave: right, R29
    (325, -44, 206, 14.1),
    (27, -7, 205, 14.1),
    (24, -1, 256, 14.0),
    (64, 29, 90, 14.2),
    (43, 6, 256, 14.2),
    (81, 29, 99, 14.2),
    (105, -8, 223, 14.3),
    (143, -42, 141, 14.2),
    (21, -3, 263, 14.3),
    (124, -44, 104, 14.2),
    (244, -34, 191, 14.1),
    (27, -8, 168, 14.1),
    (267, -18, 167, 14.2),
    (58, -25, 109, 14.2),
    (36, -4, 267, 14.1),
    (71, -23, 127, 14.0),
    (708, 34, 251, 14.1),
    (151, -88, 24, 14.1),  # Club chicane: right, R24
    (39, 91, 13, 13.4),  # left, R13 (the tightest)
    (62, -73, 25, 14.6),  # right, R25, before the line
    (181, -23, 258, 14.1),
)

SECTIONS: tuple[Section, ...] = tuple(
    Section(length=float(length), turn_deg=float(turn), min_radius=float(radius), width=width)
    for length, turn, radius, width in _TABLE
)


def section_starts(sections: Sequence[Section] = SECTIONS) -> np.ndarray:
    """Arc length at the start of each section."""
    return np.concatenate([[0.0], np.cumsum([sec.length for sec in sections])[:-1]])


def points(spacing: float = 0.5) -> np.ndarray:
    """Thruxton's rows (N, 4): x, y, w_right, w_left."""
    return build_circuit(SECTIONS, START_HEADING_DEG, spacing=spacing)


if __name__ == "__main__":
    main(None, "thruxton", points, description=__doc__.split("\n\n")[0])
