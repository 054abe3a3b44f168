"""Solved values: queries (value, gradient, optimal control) and the value file format."""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from hjspar._atomic import atomic_write
from hjspar._native import core
from hjspar._npy import npz_array, npz_metadata, require_npz
from hjspar.dynamics import Dynamics, dynamics_from_dict
from hjspar.grid import Grid
from hjspar.settings import SolverSettings

__all__ = ["SolveInfo", "Value", "load_value", "VALUE_FORMAT", "VALUE_FORMAT_VERSION"]

VALUE_FORMAT = "hjspar.value"
VALUE_FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class SolveInfo:
    """How a solve ended."""

    stop_reason: str  # "horizon" | "converged" | "max_horizon" | "cancelled"
    final_time: float  # look-back time reached, seconds
    steps: int
    last_change_rate: float  # max |dV| / dtau over the last step
    time_step: float

    @classmethod
    def from_report(cls, r: core.SolveReport) -> SolveInfo:
        return cls(r.reason.name, r.final_time, r.steps, r.last_change_rate, r.time_step)

    @property
    def converged(self) -> bool:
        return self.stop_reason == "converged"


def _states(states: np.ndarray, ndim: int) -> np.ndarray:
    s = np.ascontiguousarray(np.atleast_2d(np.asarray(states, dtype=np.float64)))
    if s.ndim != 2 or s.shape[1] != ndim:
        raise ValueError(f"states: expected shape (N, {ndim}), got {np.shape(states)}")
    return s


@dataclasses.dataclass
class Value:
    """A value function on a grid, with the model and settings that made it.

    ``values`` has the grid's shape, or ``(len(times), *grid.shape)`` when the solve asked for a
    list of horizons; queries then use the last one. Queries return NaN for states outside a
    non-periodic axis of the grid (callers that need safety must treat NaN as unsafe).
    """

    values: np.ndarray
    grid: Grid
    dynamics: Dynamics
    settings: SolverSettings
    times: np.ndarray | None = None
    info: SolveInfo | None = None

    @property
    def final(self) -> np.ndarray:
        """The value at the last horizon (the array queries use)."""
        return self.values if self.times is None else self.values[-1]

    def interpolate(self, states: np.ndarray) -> np.ndarray:
        """Multilinear interpolation at (N, ndim) states."""
        return core.interpolate(self.grid._core, self.final, _states(states, self.grid.ndim))

    def gradient(self, states: np.ndarray) -> np.ndarray:
        """(N, ndim) gradients: node central differences, interpolated multilinearly."""
        return core.gradient(self.grid._core, self.final, _states(states, self.grid.ndim))

    def optimal_control(self, states: np.ndarray) -> np.ndarray:
        """The safe control argmax_u <f(x, u), grad V(x)> in the model's order and units
        (for the kinematic car: [a, delta], Eq. 7's bang-bang law). NaN outside the grid."""
        s = _states(states, self.grid.ndim)
        grad = self.gradient(s)
        outside = ~np.all(np.isfinite(grad), axis=1)
        u = self.dynamics.optimal_control(s, np.nan_to_num(grad))
        u[outside] = np.nan
        return u

    def worst_disturbance(self, states: np.ndarray) -> np.ndarray:
        """The disturbance argmin_d <f(x, u, d), grad V(x)> that works against the safe control,
        (N, disturbance_dim) in the model's order and units. NaN outside the grid."""
        s = _states(states, self.grid.ndim)
        grad = self.gradient(s)
        outside = ~np.all(np.isfinite(grad), axis=1)
        d = np.asarray(self.dynamics.worst_disturbance(s, np.nan_to_num(grad)), dtype=np.float64)
        d[outside] = np.nan
        return d

    def metadata(self) -> dict:
        return {
            "format": VALUE_FORMAT,
            "version": VALUE_FORMAT_VERSION,
            "grid": self.grid.to_dict(),
            "dynamics": self.dynamics.to_dict(),
            "settings": self.settings.to_dict(),
            "info": dataclasses.asdict(self.info) if self.info else None,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Writes an ``.npz`` readable with NumPy alone (``np.load``): arrays ``values`` (and
        ``times``) and a JSON string ``metadata``. The write is atomic."""
        path = Path(path)
        arrays = {"values": self.values, "metadata": np.array(json.dumps(self.metadata()))}
        if self.times is not None:
            arrays["times"] = self.times
        with atomic_write(path) as f:
            np.savez(f, **arrays)
        return path


def load_value(path: str | os.PathLike[str]) -> Value:
    """Reads a file written by :meth:`Value.save`, checking that it is complete and consistent
    (array headers against the grid and the file's bytes before anything is allocated)."""
    path = Path(path)
    try:
        require_npz(path)
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
            size = os.fstat(f.fileno()).st_size
            meta = npz_metadata(data, size, VALUE_FORMAT, VALUE_FORMAT_VERSION)
            grid = Grid.from_dict(meta["grid"])
            times = None
            if "times.npy" in data.zip.namelist():
                times = npz_array(data, "times", "times", dtypes=("float64",), archive_bytes=size)
                if times.ndim != 1:
                    raise ValueError(f"times: expected a 1-D array, got shape {times.shape}")
            expected = grid.shape if times is None else (len(times), *grid.shape)
            values = npz_array(data, "values", "values", expected, ("float32", "float64"), size)
            info = SolveInfo(**meta["info"]) if meta.get("info") else None
            dynamics = dynamics_from_dict(meta["dynamics"])
            settings = SolverSettings.from_dict(meta["settings"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError, zipfile.BadZipFile, EOFError) as err:
        reason = f"the metadata has no {err.args[0]!r}" if isinstance(err, KeyError) and err.args else err
        raise ValueError(f"{path}: not a readable hjspar value file ({reason})") from err
    return Value(values=values, grid=grid, dynamics=dynamics, settings=settings, times=times, info=info)
