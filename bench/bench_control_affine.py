"""A model from NumPy (hjspar.dynamics.ControlAffine) against the same built-in model (issue 16).

Solves each of bench_vs_hj_reachability.py's problems (the same grids, l, scheme and horizon)
with the built-in model and with the same model written as ControlAffine (the car control-affine
in tan(delta), as bench/hj_reachability_models.py writes it), in this one process, alternating
the two, and prints each time, the median of the per-repeat ratios (ControlAffine time, its
sampling of f and G included, over the built-in's) and the largest value difference.

    PYTHONPATH=python python bench/bench_control_affine.py [--quick] [--only NAME] [--repeats R]

A second mode times one built-in problem for comparing builds side by side (each build's
package first on PYTHONPATH, in alternating runs):

    PYTHONPATH=python python bench/bench_control_affine.py --builtin-only --only car4d_very_high
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_vs_hj_reachability as vs  # noqa: E402  (the problems, l and constants)
import hjspar  # noqa: E402


def dubins_control_affine() -> hjspar.dynamics.Dynamics:
    from hjspar.dynamics import ControlAffine  # not on builds before it (--builtin-only runs there)

    def f(x: np.ndarray) -> np.ndarray:
        theta = x[..., 2]
        return np.stack(
            [vs.DUBINS_SPEED * np.cos(theta), vs.DUBINS_SPEED * np.sin(theta), 0 * theta], axis=-1
        )

    def G(x: np.ndarray) -> np.ndarray:
        return np.array([[0.0], [0.0], [1.0]])

    w = vs.DUBINS_MAX_TURN_RATE
    return ControlAffine(f, G, control_bounds=([-w], [w]))


def car_control_affine() -> hjspar.dynamics.Dynamics:
    from hjspar.dynamics import ControlAffine

    def f(x: np.ndarray) -> np.ndarray:
        v, psi = x[..., 2], x[..., 3]
        return np.stack([v * np.cos(psi), v * np.sin(psi), 0 * v, 0 * v], axis=-1)

    def G(x: np.ndarray) -> np.ndarray:
        g = np.zeros((*x.shape[:-1], 4, 2))
        g[..., 2, 0] = 1.0
        g[..., 3, 1] = x[..., 2] / vs.CAR_WHEELBASE
        return g

    (a_lo, a_hi), (s_lo, s_hi) = vs.CAR_ACCEL_BOUNDS, vs.CAR_STEER_BOUNDS
    return ControlAffine(f, G, control_bounds=([a_lo, math.tan(s_lo)], [a_hi, math.tan(s_hi)]))


def builtin(p: vs.Problem) -> hjspar.dynamics.Dynamics:
    if p.model == "dubins":
        return hjspar.dynamics.DubinsCar(speed=vs.DUBINS_SPEED, max_turn_rate=vs.DUBINS_MAX_TURN_RATE)
    return hjspar.dynamics.KinematicCar(
        wheelbase=vs.CAR_WHEELBASE, accel_bounds=vs.CAR_ACCEL_BOUNDS, steer_bounds=vs.CAR_STEER_BOUNDS
    )


def timed_solve(p: vs.Problem, dyn: hjspar.dynamics.Dynamics, l: np.ndarray) -> tuple[float, np.ndarray]:
    grid = hjspar.Grid(p.lo, p.hi, p.shape, periodic_dims=p.periodic_dims)
    settings = hjspar.SolverSettings.with_accuracy(
        p.preset, dissipation="global", cfl=vs.CFL, avoid="min_hamiltonian", dtype="float32"
    )
    start = time.perf_counter()
    value = hjspar.solve(settings, dyn, grid, l, horizon=p.horizon)
    return time.perf_counter() - start, value.values


def compare(p: vs.Problem, repeats: int) -> str:
    l = vs.failure_margin(p)
    ours = dubins_control_affine() if p.model == "dubins" else car_control_affine()
    times: dict[str, list[float]] = {"builtin": [], "control_affine": []}
    ratios, diff = [], 0.0
    for r in range(repeats):
        order = ("builtin", "control_affine") if r % 2 == 0 else ("control_affine", "builtin")
        values = {}
        for name in order:
            seconds, values[name] = timed_solve(p, builtin(p) if name == "builtin" else ours, l)
            times[name].append(seconds)
        ratios.append(times["control_affine"][-1] / times["builtin"][-1])
        diff = max(diff, float(np.max(np.abs(values["builtin"] - values["control_affine"]))))
    fmt = " ".join
    return (
        f"{p.name:18s} built-in {fmt(f'{t:7.2f}' for t in times['builtin'])} s | "
        f"ControlAffine {fmt(f'{t:7.2f}' for t in times['control_affine'])} s | "
        f"ratio median {statistics.median(ratios):.2f}x (each: {fmt(f'{x:.2f}' for x in ratios)}) | "
        f"max |dV| {diff:.1e}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller grids, for a fast check")
    ap.add_argument("--only", action="append", metavar="NAME", help="a problem or a model; repeatable")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--builtin-only", action="store_true", help="time only the built-in model")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    ours = [p for p in vs.problems(args.quick) if p.model in ("dubins", "car4d")]
    chosen = vs.select(ours, args.only)
    print(f"hjspar from {Path(hjspar.__file__).parent}, {hjspar._native.core.max_threads()} thread(s)")
    for p in chosen:
        if args.builtin_only:
            l = vs.failure_margin(p)
            seconds = [timed_solve(p, builtin(p), l)[0] for _ in range(args.repeats)]
            print(f"{p.name:18s} built-in {' '.join(f'{t:7.2f}' for t in seconds)} s", flush=True)
        else:
            print(compare(p, args.repeats), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
