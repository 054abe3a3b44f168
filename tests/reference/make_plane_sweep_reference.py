"""Writes plane_sweep_reference.npz: higher-order values made by the line sweep, on grids that
reach the plane sweep's edge cases.

tests/test_solver_plane_sweep.py checks that the sweep of ENO2/WENO3/WENO5 by pieces of planes
(cpp/solver/src/high_order_plane_sweep.hpp) reproduces these arrays (bit for bit in float32; in
float64 up to how the compiler fuses multiply-adds, see the test). Made with the
build of main at 103b0dc (before that sweep, when every such solve took the line sweep), from the
repository root, with that build's package first on the path:

    PYTHONPATH=<main's python> python tests/reference/make_plane_sweep_reference.py

Rerun it only if the solver's arithmetic is meant to change (and say so in the commit).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import hjspar

OUT = Path(__file__).with_name("plane_sweep_reference.npz")

# name: (model, grid shape, periodic axes, scheme, avoid, dtype). The plane is the last two axes.
CASES: dict[str, tuple[str, tuple[int, ...], tuple[int, ...], str, str, str]] = {
    # 4 speed rows: fewer than a WENO5 stencil, every row interface reads ghost rows.
    "car_few_rows_weno5": ("car", (9, 7, 4, 10), (), "weno5", "min_with_l", "float32"),
    # rows read in place away from the plane's edges; float64.
    "car_eno2_float64": ("car", (6, 11, 9, 12), (3,), "eno2", "min_hamiltonian", "float64"),
    # periodic rows (y) and outer axis (x): wrapped ghost rows and planes.
    "dubins_periodic_weno5": ("dubins", (12, 21, 16), (0, 1, 2), "weno5", "min_with_l", "float32"),
    # a 41 x 40 plane splits into two pieces.
    "dubins_pieces_weno3": ("dubins", (7, 41, 40), (2,), "weno3", "none", "float32"),
}


def solve_case(name: str) -> np.ndarray:
    model, shape, periodic, scheme, avoid, dtype = CASES[name]
    if model == "car":
        grid = hjspar.Grid(
            [0.0, -8.0, 0.0, -math.pi], [20.0, 8.0, 20.0, math.pi], list(shape), periodic_dims=periodic
        )
        dynamics: hjspar.dynamics.Dynamics = hjspar.dynamics.KinematicCar(
            wheelbase=3.0, accel_bounds=(-6.0, 3.0), steer_bounds=(-0.35, 0.35)
        )
        l = 6.0 - np.abs(grid.states()[..., 1])
    else:
        grid = hjspar.Grid([-3.0, -3.0, -math.pi], [3.0, 3.0, math.pi], list(shape), periodic_dims=periodic)
        dynamics = hjspar.dynamics.DubinsCar()
        l = np.hypot(grid.states()[..., 0] - 0.3, grid.states()[..., 1]) - 1.0
    settings = hjspar.SolverSettings(
        upwind_scheme=scheme, time_integrator_order=3, dissipation="global", avoid=avoid, dtype=dtype
    )
    return hjspar.solve(settings, dynamics, grid, l, horizon=0.5).values


def main() -> None:
    arrays = {name: solve_case(name) for name in CASES}
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes): {', '.join(arrays)}")


if __name__ == "__main__":
    main()
