"""Whole-circuit safety values: the file format and the runtime lookup.

A track value file (``.hjv``, a NumPy ``.npz``) holds, for every segment, its 4D value array
(``segment_0000``, ...), plus ``track_points`` (the validated track rows, so the file stands
alone) and a JSON ``metadata`` string: format and version, the solve parameters (dynamics and
solver settings included), the track's fingerprint, and each segment's core, frame and grid.
It is written atomically and checked on load: a truncated or partial file is never read as a
valid value.

Lookup is in C++ (``cpp/track/include/hjspar/track_value.hpp``): for world states (x, y, v, psi) it
finds the segment whose core holds the state's projection onto the centreline and interpolates
multilinearly in that segment's frame. What a state off its segment's grid gets is the file's
lookup policy, ``params.lookup`` in the metadata:

- ``"off_grid_unsafe"`` (hjspar's presets, and every file written before the policy was
  recorded): states off every grid, or above the grids' top speed, are unsafe: their value is
  ``min(l(x, y), -1)`` (never NaN, never safe) and their control is "brake, wheels straight". So
  are states heading against the race direction faster than ``SolveParams.backward_speed_max``
  (their braking distance would leave the grid upstream).
- ``"clip"`` (``--preset paper``, as the SPAR release's SafeSAC looked its value up): every finite
  state is moved onto the nearest point of its segment's grid along each non-periodic axis (x,
  y, v, and a heading axis that covers a range rather than the circle) and answered there: a car
  faster than the top speed reads the top speed's value, one beside the rectangle its edge's.

Non-finite states are unsafe under either policy.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from hjspar import vehicle
from hjspar._atomic import atomic_write
from hjspar._native import core
from hjspar._npy import npz_array, npz_metadata, require_npz
from hjspar.segments import Segment, SolveParams
from hjspar.track import Track

__all__ = [
    "TrackValue",
    "check_track_value_file",
    "load_track_value",
    "TRACK_VALUE_FORMAT",
    "TRACK_VALUE_VERSION",
    "OFF_GRID_VALUE",
]

TRACK_VALUE_FORMAT = "hjspar.track_value"
TRACK_VALUE_VERSION = 1
OFF_GRID_VALUE = -1.0


def _segment_key(index: int) -> str:
    return f"segment_{index:04d}"


class TrackValue:
    """The safety value over a whole circuit, queried at world states ``(N, 4)``: x, y, v, psi."""

    def __init__(
        self,
        track: Track,
        params: SolveParams,
        segments: list[Segment],
        values: list[np.ndarray],
        solve_info: list[dict] | None = None,
    ) -> None:
        if len(segments) != len(values):
            raise ValueError("TrackValue: one value array per segment is needed")
        for seg, v in zip(segments, values, strict=True):
            if v.shape != seg.grid.shape:
                raise ValueError(
                    f"TrackValue: segment {seg.index} values have shape {v.shape}, grid {seg.grid.shape}"
                )
        self.track, self.params, self.segments = track, params, segments
        self.values = [np.ascontiguousarray(v, dtype=np.float32) for v in values]
        self.solve_info = solve_info or [{} for _ in segments]
        accel_min, accel_max = params.accel_bounds
        self._core = core.TrackValue(
            track._native,
            [
                (s.grid._core, s.origin[0], s.origin[1], s.angle, s.s_begin, s.s_end, v)
                for s, v in zip(segments, self.values, strict=True)
            ],
            accel_min,
            accel_max,
            params.steer_bounds[1],
            params.backward_speed_max,
            params.lookup,
        )

    def __copy__(self) -> TrackValue:
        return self

    def __deepcopy__(self, memo: dict) -> TrackValue:
        # Copies share the value: the C++ lookup holds views of the arrays, nothing in hjspar
        # changes them, and Gymnasium deep-copies wrapper arguments into env specs, while a
        # circuit value can be gigabytes.
        return self

    @staticmethod
    def _states(states: np.ndarray) -> np.ndarray:
        s = np.ascontiguousarray(np.atleast_2d(np.asarray(states, dtype=np.float64)))
        if s.ndim != 2 or s.shape[1] != 4:
            raise ValueError(f"states: expected shape (N, 4) (x, y, v, psi), got {np.shape(states)}")
        return s

    def interpolate(self, states: np.ndarray) -> np.ndarray:
        """V at world states; negative (unsafe) off every grid, unless the lookup policy clips."""
        return self._core.value(self._states(states))

    def gradient(self, states: np.ndarray) -> np.ndarray:
        """dV/d(x, y, v, psi) in the world frame, (N, 4); zeros off every grid (at the clipped
        state under the "clip" policy)."""
        return self._core.query(self._states(states))[1]

    def optimal_control(self, states: np.ndarray) -> np.ndarray:
        """The safe control of Eq. 7 as the simulator's normalised [steer, accel] in [-1, 1]."""
        return self._core.query(self._states(states))[2]

    def query(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, gradient, normalised control) in one pass."""
        return self._core.query(self._states(states))

    def segment_at(self, s: float) -> int:
        return int(self._core.segment_at(float(s)))

    @property
    def cells(self) -> int:
        return sum(seg.grid.size for seg in self.segments)

    def metadata(self) -> dict:
        return {
            "format": TRACK_VALUE_FORMAT,
            "version": TRACK_VALUE_VERSION,
            "params": self.params.to_dict(),
            "dynamics": self.params.dynamics.to_dict(),
            "settings": self.params.settings.to_dict(),
            "track": {
                # the file's name, not the path it was given by: a solve from another folder
                # writes the same bytes, so a value file's SHA-256 names its content
                "source": Path(self.track.source).name,
                "fingerprint": self.track.fingerprint,
                "length": self.track.length,
            },
            "segments": [s.to_dict() for s in self.segments],
            # without wall-clock times (hjspar-solve prints them): the file is a function of the
            # plan and the build, and re-solving reproduces its hash
            "solve_info": [{k: v for k, v in info.items() if k != "seconds"} for info in self.solve_info],
            "off_grid_value": OFF_GRID_VALUE,
            "control_units": {
                "steer": vehicle.MAX_STEER,
                "accel": [vehicle.ACCEL_MIN, vehicle.ACCEL_MAX],
            },
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        path = Path(path)
        arrays = {_segment_key(s.index): v for s, v in zip(self.segments, self.values, strict=True)}
        arrays["track_points"] = self.track.points
        arrays["metadata"] = np.array(json.dumps(self.metadata()))
        with atomic_write(path) as f:
            np.savez(f, **arrays)
        return path

    def __repr__(self) -> str:
        return (
            f"TrackValue({self.track.source!r}, {len(self.segments)} segments, {self.cells:,} cells, "
            f"preset {self.params.preset!r}, disturbance {self.params.describe_disturbance()})"
        )


def load_track_value(path: str | os.PathLike[str]) -> TrackValue:
    """Reads a file written by :meth:`TrackValue.save` (``hjspar-solve``'s output), verifying it.

    Each array's header is checked against the recorded grids and the bytes in the file before
    anything is allocated, and segment values must be finite float32 (a NaN or inf could make
    the shield trust, or distrust, a state for no reason).
    """
    path = Path(path)
    try:
        require_npz(path)
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
            size = os.fstat(f.fileno()).st_size
            meta = _metadata(data, size)
            segments = [Segment.from_dict(d) for d in meta["segments"]]
            values = [_segment_values(data, s, size) for s in segments]
            points = npz_array(data, "track_points", "track_points", dtypes=("float64",), archive_bytes=size)
            track = Track.from_points(points, source=meta["track"]["source"])
            fingerprint = meta["track"]["fingerprint"]
            params = SolveParams.from_dict(meta["params"])
            solve_info = meta.get("solve_info")
    except _ERRORS as err:
        reason = f"the metadata has no {err.args[0]!r}" if isinstance(err, KeyError) and err.args else err
        raise ValueError(f"{path}: not a complete hjspar track value file ({reason})") from err
    if track.fingerprint != fingerprint:
        raise ValueError(f"{path}: the stored track does not match its recorded fingerprint")
    return TrackValue(track, params, segments, values, solve_info)


_ERRORS = (OSError, KeyError, ValueError, TypeError, AttributeError, zipfile.BadZipFile, EOFError)


def _metadata(data: np.lib.npyio.NpzFile, size: int) -> dict:
    return npz_metadata(data, size, TRACK_VALUE_FORMAT, TRACK_VALUE_VERSION)


def check_track_value_file(path: str | os.PathLike[str]) -> dict:
    """The metadata of a track value file, read without its arrays: a quick check, before a long
    job, that a path names an ``hjspar-solve`` output (ValueError naming the file otherwise)."""
    try:
        require_npz(path)
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
            meta = _metadata(data, os.fstat(f.fileno()).st_size)
            [Segment.from_dict(d) for d in meta["segments"]]
            return meta
    except _ERRORS as err:
        reason = f"the metadata has no {err.args[0]!r}" if isinstance(err, KeyError) and err.args else err
        raise ValueError(f"{path}: not a complete hjspar track value file ({reason})") from err


def _segment_values(data: np.lib.npyio.NpzFile, segment: Segment, archive_bytes: int) -> np.ndarray:
    what = f"segment {segment.index} values"
    values = npz_array(
        data, _segment_key(segment.index), what, segment.grid.shape, ("float32",), archive_bytes
    )
    bad = values.size - int(np.count_nonzero(np.isfinite(values)))
    if bad:
        raise ValueError(f"{what}: {bad:,} nodes are NaN or infinite; values must be finite")
    return values
