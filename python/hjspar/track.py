"""Race tracks: a smooth closed centreline with left/right widths (the TUM racetrack-database
CSV format), its boundary curves, projection onto it, and the exact signed distance to its edges.

The geometry lives in C++ (``cpp/track/include/hjspar/track.hpp``); this is a NumPy facade over it.
Queries take arrays of any leading shape: points ``(..., 2)``, arc lengths ``(...)``.
"""

from __future__ import annotations

import hashlib
import os
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from hjspar._atomic import atomic_write
from hjspar._native import core

#: Raised for bad track data (a ValueError); the message names the file and line and the reason.
TrackError = core.TrackError

_HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


class Projection(NamedTuple):
    """Points in the track's frame: arc length of the nearest centreline point, offset from the
    centreline (positive left), and the centreline heading there."""

    s: np.ndarray
    lateral: np.ndarray
    heading: np.ndarray


class Widths(NamedTuple):
    left: np.ndarray
    right: np.ndarray


class Boundaries(NamedTuple):
    """Closed polylines ``(M + 1, 2)`` of the track's edges (the last row repeats the first)."""

    left: np.ndarray
    right: np.ndarray


def _finite(values: np.ndarray, name: str) -> None:
    if not np.isfinite(values).all():
        bad = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(f"{name}: non-finite value at index {tuple(int(i) for i in bad)}")


def _points(xy: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
    arr = np.asarray(xy, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise ValueError(f"xy: expected points of shape (..., 2), got shape {arr.shape}")
    _finite(arr, "xy")
    return np.ascontiguousarray(arr.reshape(-1, 2)), arr.shape[:-1]


def _arc_lengths(s: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
    arr = np.asarray(s, dtype=np.float64)
    _finite(arr, "s")
    return np.ascontiguousarray(arr.reshape(-1)), arr.shape


class Track:
    """A closed race track. Build one with :meth:`from_csv` or :meth:`from_points`.

    Coordinates are metres; headings are counter-clockwise from +x in (-pi, pi]; ``s`` is the
    centreline arc length from the first row, wrapped into [0, length). ``signed_distance`` is
    the Euclidean distance to the nearest edge, positive on the drivable area, exact to
    ``distance_tolerance`` (under 1 mm).
    """

    def __init__(self, native: core.Track) -> None:
        if not isinstance(native, core.Track):
            raise TypeError(
                "Track: build one with Track.from_csv(path) or Track.from_points(rows), "
                f"not Track({type(native).__name__})"
            )
        self._native = native

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> Track:
        """Reads a TUM racetrack-database CSV (``x_m, y_m, w_tr_right_m, w_tr_left_m`` rows in
        race direction, a ``#`` header, the loop closed implicitly). Raises :class:`TrackError`."""
        return cls(core.Track.from_csv(os.fspath(path)))

    @classmethod
    def from_points(cls, points: ArrayLike, source: str = "<points>") -> Track:
        """Builds a track from rows ``(N, 4)``: x, y, right width, left width (as in the CSV)."""
        arr = np.asarray(points, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise ValueError(f"points: expected shape (N, 4) (x, y, w_right, w_left), got {arr.shape}")
        return cls(core.Track.from_points(np.ascontiguousarray(arr), source))

    @property
    def length(self) -> float:
        """Centreline length in metres."""
        return float(self._native.length)

    @property
    def clockwise(self) -> bool:
        """Whether the race direction is clockwise seen from above."""
        return bool(self._native.clockwise)

    @property
    def source(self) -> str:
        return str(self._native.source)

    @property
    def distance_tolerance(self) -> float:
        """Largest deviation (m) of the polylines behind signed_distance from the true edges."""
        return float(self._native.distance_tolerance)

    @cached_property
    def points(self) -> np.ndarray:
        """The validated rows ``(N, 4)``: x, y, w_right, w_left (read-only)."""
        rows = self._native.points
        rows.flags.writeable = False
        return rows

    @cached_property
    def fingerprint(self) -> str:
        """SHA-256 (hex) of the validated rows: equal for equal track data, whatever the file."""
        digest = hashlib.sha256(b"hjspar-track-v1\0")
        digest.update(np.ascontiguousarray(self.points, dtype="<f8").tobytes())
        return digest.hexdigest()

    def signed_distance(self, xy: ArrayLike) -> np.ndarray:
        """Distance (m) to the nearest edge for points ``(..., 2)``: positive on the track."""
        flat, shape = _points(xy)
        return self._native.signed_distance(flat).reshape(shape)

    def project(self, xy: ArrayLike) -> Projection:
        """The nearest centreline point of each of the points ``(..., 2)``."""
        flat, shape = _points(xy)
        s, lateral, heading = self._native.project(flat)
        return Projection(s.reshape(shape), lateral.reshape(shape), heading.reshape(shape))

    def position(self, s: ArrayLike) -> np.ndarray:
        """Centreline points ``(..., 2)`` at arc lengths s."""
        flat, shape = _arc_lengths(s)
        return self._native.position(flat).reshape((*shape, 2))

    def heading(self, s: ArrayLike) -> np.ndarray:
        """Centreline heading (rad) at arc lengths s."""
        flat, shape = _arc_lengths(s)
        return self._native.heading(flat).reshape(shape)

    def curvature(self, s: ArrayLike) -> np.ndarray:
        """Centreline curvature (1/m, positive turning left) at arc lengths s."""
        flat, shape = _arc_lengths(s)
        return self._native.curvature(flat).reshape(shape)

    def widths(self, s: ArrayLike) -> Widths:
        """Distances (m) from the centreline to the left and right edges at arc lengths s."""
        flat, shape = _arc_lengths(s)
        return Widths(
            self._native.width_left(flat).reshape(shape),
            self._native.width_right(flat).reshape(shape),
        )

    def boundaries(self, spacing: float = 0.5) -> Boundaries:
        """The left and right edges sampled about ``spacing`` metres apart along the centreline,
        as closed polylines for plotting."""
        if not spacing > 0:
            raise ValueError(f"spacing: must be positive, got {spacing}")
        n = max(4, int(np.ceil(self.length / spacing)))
        s = self.length * np.arange(n + 1) / n
        s[-1] = 0.0  # close the loop on the first point exactly
        centre, heading, (left, right) = self.position(s), self.heading(s), self.widths(s)
        normal = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
        return Boundaries(centre + left[:, None] * normal, centre - right[:, None] * normal)

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Writes the rows as a TUM racetrack-database CSV, atomically and losslessly (reading it
        back gives the same fingerprint)."""
        lines = [_HEADER]
        lines.extend(",".join(repr(float(v)) for v in row) + "\n" for row in self.points)
        with atomic_write(path, "w") as f:
            f.writelines(lines)

    def __reduce__(self) -> tuple:
        # Pickled as its rows (worker processes rebuild the geometry, which is deterministic).
        return (Track.from_points, (np.array(self.points), self.source))

    def __repr__(self) -> str:
        widths = self.points[:, 2] + self.points[:, 3]
        direction = "clockwise" if self.clockwise else "counter-clockwise"
        return (
            f"Track({Path(self.source).name!r}, length={self.length:.1f} m, {direction}, "
            f"{len(self.points)} points, width {widths.min():.1f}-{widths.max():.1f} m)"
        )
