"""hjspar: Hamilton-Jacobi reachability for safe reinforcement learning in autonomous racing.

The level-set solver (``Grid``, ``dynamics``, ``SolverSettings``, ``solve``) runs in C++ with
OpenMP, and so do the track geometry (``Track``, the bundled circuits in ``tracks``) and the
whole-circuit value lookup (``TrackValue``, from ``hjspar-solve``);
everything above it is built on these pieces: the racing env (``envs``), the HJ safety shield
(``wrappers``), agents, pretraining datasets (``data``) and experiments.
"""

from hjspar import agents, data, dynamics, envs, metrics, tracks, wrappers  # envs registers the ids
from hjspar.grid import Grid
from hjspar.settings import SolverSettings
from hjspar.solver import solve
from hjspar.track import Track, TrackError
from hjspar.track_value import TrackValue, load_track_value
from hjspar.value import SolveInfo, Value, load_value

__version__ = "0.1.0"

__all__ = [
    "Grid",
    "SolveInfo",
    "SolverSettings",
    "Track",
    "TrackError",
    "TrackValue",
    "Value",
    "agents",
    "data",
    "dynamics",
    "envs",
    "load_track_value",
    "load_value",
    "metrics",
    "solve",
    "tracks",
    "wrappers",
]
