"""The discounted fixed point of Eq. 6 on a grid, against the study's evaluation sets.

Exact value iteration V <- (1 - gamma) l + gamma min{l, max_u V(x'_u)} with the study's exact
one-step transitions (dt = 0.05 s) and (multi)linear interpolation of V at x'. It tells how well
the discounted value itself classifies states at a given gamma, with no learning involved.

    PYTHONPATH=python python results/appendix_a/investigation/value_iteration.py \
        double_integrator 0.98,0.985,0.99,0.995 --shape 301,401
    PYTHONPATH=python python results/appendix_a/investigation/value_iteration.py \
        dubins 0.985,0.99,0.999 --shape 61,61,61
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.ndimage import map_coordinates

from hjspar.experiments import appendix_a as study


def grid_axes(system: study.System, shape: tuple[int, ...]) -> list[np.ndarray]:
    """Node coordinates per axis; a periodic axis leaves out its upper end (it is the lower)."""
    return [
        np.linspace(lo, hi, n, endpoint=k not in system.periodic_dims)
        for k, (lo, hi, n) in enumerate(zip(system.lo, system.hi, shape, strict=True))
    ]


def fractional_index(system: study.System, shape: tuple[int, ...], states: np.ndarray) -> np.ndarray:
    """(d, N) grid coordinates of states, as map_coordinates takes them."""
    rows = []
    for k, (lo, hi, n) in enumerate(zip(system.lo, system.hi, shape, strict=True)):
        cells = n if k in system.periodic_dims else n - 1
        rows.append((states[:, k] - lo) / (hi - lo) * cells)
    return np.stack(rows)


def interpolate(system: study.System, value: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Linear interpolation; a periodic axis is closed by repeating its first layer."""
    for k in system.periodic_dims:
        value = np.concatenate([value, np.take(value, [0], axis=k)], axis=k)
    return map_coordinates(value, index, order=1, mode="nearest")


def value_iteration(
    system: study.System, shape: tuple[int, ...], gamma: float, dt: float = 0.05, tol: float = 1e-7
) -> np.ndarray:
    """Iterates from V = l until no node changes by more than ``tol``."""
    mesh = np.meshgrid(*grid_axes(system, shape), indexing="ij")
    states = np.stack([m.ravel() for m in mesh], axis=1)
    margin = system.margin(states).reshape(shape)
    next_index = [
        fractional_index(system, shape, system.step(states, np.full(len(states), u), dt))
        for u in system.controls
    ]
    value = margin.copy()
    while True:
        best = np.max([interpolate(system, value, i) for i in next_index], axis=0).reshape(shape)
        updated = (1.0 - gamma) * margin + gamma * np.minimum(margin, best)
        change = float(np.abs(updated - value).max())
        value = updated
        if change < tol:
            return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("system", choices=list(study.SYSTEMS))
    parser.add_argument("gammas", help="comma-separated discounts")
    parser.add_argument("--shape", required=True, help="grid nodes per axis, comma-separated")
    parser.add_argument("--ground-truth", type=Path, default=Path("results/appendix_a/ground_truth"))
    args = parser.parse_args()
    system = study.SYSTEMS[args.system]
    shape = tuple(int(n) for n in args.shape.split(","))
    truth = study.load_or_solve_ground_truth(system, args.ground_truth)
    evaluation = study.make_evaluation_sets(system, truth)
    for gamma in (float(g) for g in args.gammas.split(",")):
        value = value_iteration(system, shape, gamma)
        accuracies = [
            np.mean((interpolate(system, value, fractional_index(system, shape, e.states)) >= 0) == e.safe)
            for e in evaluation
        ]
        print(
            f"{args.system} {shape} gamma {gamma}: uniform {100 * accuracies[0]:.1f} %, "
            f"band {100 * accuracies[1]:.1f} %",
            flush=True,
        )


if __name__ == "__main__":
    main()
