"""``solve``: the level-set solver for avoid (safety) problems, in hj_reachability's spirit."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence

import numpy as np

from hjspar._native import core
from hjspar.dynamics import Dynamics
from hjspar.grid import Grid
from hjspar.settings import SolverSettings
from hjspar.value import SolveInfo, Value

__all__ = ["solve", "available_memory_bytes"]

Progress = Callable[[float, float], bool | None]


def available_memory_bytes() -> int:
    """Memory this process can still get: the machine's (MemAvailable on Linux), or what its
    cgroup's limit leaves where that is less (a container, a batch job's memory limit)."""
    available = _machine_available_bytes()
    room = _cgroup_room_bytes()
    return available if room is None else min(available, room)


def _machine_available_bytes() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")


# (limit, usage) files of cgroup v2, then v1
_CGROUP_FILES = (
    ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
    ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
)


def _cgroup_room_bytes() -> int | None:
    """The cgroup's memory limit less its usage, or None without a limit."""
    for limit_file, usage_file in _CGROUP_FILES:
        try:
            with open(limit_file) as f:
                limit = f.read().strip()
            with open(usage_file) as f:
                usage = int(f.read().strip())
        except (OSError, ValueError):
            continue
        if limit == "max" or not limit.isdigit() or int(limit) >= 1 << 60:  # v1 spells none as ~2^63
            return None
        return max(0, int(limit) - usage)
    return None


def _horizons(horizon: float | Sequence[float] | None) -> tuple[list[float], bool]:
    """The look-back times to return and whether a list was asked for."""
    if horizon is None:
        return [math.inf], False
    if np.ndim(horizon) == 0:
        return [float(horizon)], False  # type: ignore[arg-type]
    hs = [float(h) for h in horizon]  # type: ignore[union-attr]
    if not hs:
        raise ValueError("solve: horizon list is empty")
    return hs, True


def solve(
    settings: SolverSettings,
    dynamics: Dynamics,
    grid: Grid,
    l: np.ndarray,
    horizon: float | Sequence[float] | None = None,
    progress: Progress | None = None,
) -> Value:
    """Computes the safety value V(x) = max_u min_d min_{t <= T} l(x(t)) on ``grid``.

    Args:
        settings: schemes and tolerances (:meth:`SolverSettings.with_accuracy` for presets).
        dynamics: the model; its controls maximise the value, its disturbance (if any)
            minimises it. A :class:`~hjspar.dynamics.ControlAffine` model is sampled on the grid
            first (its samples count in the memory check).
        grid: the state grid; its axis count must match the model's state dimension.
        l: the signed distance to the failure set on the grid (positive where allowed).
        horizon: look-back time T in seconds; ``None`` runs until converged (max |dV|/dtau below
            ``settings.convergence_tolerance``, giving up at ``settings.max_horizon``). A sequence
            of non-decreasing times returns values stacked along a new first axis (a time of 0
            gives ``l`` itself, as hj_reachability's ``values[0]``).
        progress: called after every time step with (look-back time, max |dV|/dtau); returning
            ``False`` cancels the solve.

    Returns:
        a :class:`Value` holding the values (``settings.dtype``), the grid, dynamics and settings.
    """
    if not isinstance(grid, Grid):
        raise TypeError(f"solve: grid must be an hjspar.Grid, got {type(grid).__name__}")
    if not isinstance(dynamics, Dynamics):
        raise TypeError(f"solve: dynamics must be an hjspar dynamics model, got {type(dynamics).__name__}")
    dynamics._check_grid(grid)
    l = np.asarray(l)
    if l.shape != grid.shape:
        raise ValueError(f"solve: l has shape {l.shape}, the grid has shape {grid.shape}")
    if not np.issubdtype(l.dtype, np.number):
        raise ValueError(f"solve: l must be numeric, got dtype {l.dtype}")
    horizons, stacked = _horizons(horizon)
    for h in horizons:
        if math.isnan(h) or h < 0:
            raise ValueError(f"solve: horizons are look-back times and must be >= 0, got {h}")
    if any(b < a for a, b in zip(horizons, horizons[1:], strict=False)):
        raise ValueError(f"solve: horizons must be non-decreasing, got {horizons}")
    if math.isinf(horizons[-1]) and any(math.isinf(h) for h in horizons[:-1]):
        raise ValueError("solve: only the last horizon may be infinite (converge)")

    dtype = settings.numpy_dtype
    needed = core.scratch_bytes(grid._core, dtype.itemsize, core.max_threads())
    needed += (len(horizons) + 1) * grid.size * dtype.itemsize
    model_bytes = dynamics._solve_bytes(grid, dtype)  # a ControlAffine model's samples
    needed += model_bytes
    available = available_memory_bytes()
    if needed > available:
        samples = (
            f" ({model_bytes / 2**30:.2f} GiB of it for the samples of f, G and H)" if model_bytes else ""
        )
        raise ValueError(
            f"solve: needs about {needed / 2**30:.2f} GiB for a grid of {grid.size:,} cells{samples} "
            "but only "
            f"{available / 2**30:.2f} GiB is available; use a coarser grid or fewer horizons"
        )
    l_typed = np.ascontiguousarray(l, dtype=dtype)
    if not np.all(np.isfinite(l_typed)):
        raise ValueError("solve: l has non-finite entries (NaN or inf); it must be finite on every node")

    values, report = dynamics._solve(grid, l_typed, horizons, settings.to_config(), progress)
    info = SolveInfo.from_report(report)
    return Value(
        values=values if stacked else values[0],
        grid=grid,
        dynamics=dynamics,
        settings=settings,
        times=np.asarray(horizons, dtype=np.float64) if stacked else None,
        info=info,
    )
