"""Writes kinematic_car_reference.npz: KinematicCar values made by the solver before disturbances.

tests/test_solver_disturbance.py checks that today's solver, with no disturbance and with explicit
zero disturbance bounds, reproduces these arrays bit for bit. Made with the build of main at
0c63f44 (before the disturbance change), from the repository root:

    PYTHONPATH=python python tests/reference/make_kinematic_car_reference.py

Rerun it only if the solver's arithmetic is meant to change (and say so in the commit).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import hjspar

OUT = Path(__file__).with_name("kinematic_car_reference.npz")

# name: (accuracy, dissipation, avoid, speed bounds, dtype)
CASES: dict[str, tuple[str, str, str, tuple[float, float] | None, str]] = {
    "very_high_global": ("very_high", "global", "min_with_l", (0.0, 20.0), "float32"),
    "low_local": ("low", "local", "min_hamiltonian", None, "float32"),
    "high_local_float64": ("high", "local", "min_with_l", (0.0, 20.0), "float64"),
}


def reference_grid() -> hjspar.Grid:
    return hjspar.Grid(
        [0.0, -8.0, 0.0, -math.pi], [20.0, 8.0, 20.0, math.pi], [6, 11, 9, 12], periodic_dims=(3,)
    )


def reference_l(grid: hjspar.Grid) -> np.ndarray:
    return 6.0 - np.abs(grid.states()[..., 1])


def solve_case(name: str, **car_overrides: object) -> np.ndarray:
    accuracy, dissipation, avoid, speed_bounds, dtype = CASES[name]
    grid = reference_grid()
    car = hjspar.dynamics.KinematicCar(
        wheelbase=3.0,
        accel_bounds=(-6.0, 3.0),
        steer_bounds=(-0.35, 0.35),
        speed_bounds=speed_bounds,
        **car_overrides,
    )
    settings = hjspar.SolverSettings.with_accuracy(
        accuracy, dissipation=dissipation, avoid=avoid, dtype=dtype
    )
    return hjspar.solve(settings, car, grid, reference_l(grid), horizon=1.0).values


def main() -> None:
    arrays = {name: solve_case(name) for name in CASES}
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes): {', '.join(arrays)}")


if __name__ == "__main__":
    main()
