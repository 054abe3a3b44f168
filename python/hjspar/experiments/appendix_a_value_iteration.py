"""The discounted fixed point of Eq. 6 on a grid, against Appendix A's evaluation sets.

Exact value iteration V <- (1 - gamma) l + gamma min{l, max_u V(x'_u)} with the study's exact
one-step transitions (dt = 0.05 s) and multilinear interpolation of V at x' (a successor beyond
the state box reads the nearest edge). It tells how well the discounted value itself classifies
states at a given gamma, with no learning involved: the ceilings in results/appendix_a/README.md.

    PYTHONPATH=python python -m hjspar.experiments.appendix_a_value_iteration \\
        double_integrator 0.98,0.985,0.99,0.995 --shape 301,401
    PYTHONPATH=python python -m hjspar.experiments.appendix_a_value_iteration \\
        dubins 0.985,0.99,0.999 --shape 61,61,61

Imports numpy and hjspar only (the interpolation is the solver's own).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hjspar._native import core
from hjspar.experiments import appendix_a as study
from hjspar.grid import Grid

__all__ = ["accuracies", "main", "value_iteration"]


def interpolate(grid: Grid, value: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Multilinear interpolation; states beyond a non-periodic edge read the edge (clamped)."""
    clamped = np.array(states, dtype=np.float64)
    for k in range(grid.ndim):
        if k not in grid.periodic_dims:
            np.clip(clamped[:, k], grid.lo[k], grid.hi[k], out=clamped[:, k])
    return core.interpolate(grid._core, value, clamped)


def value_iteration(
    system: study.System, shape: Sequence[int], gamma: float, dt: float = 0.05, tol: float = 1e-7
) -> tuple[Grid, np.ndarray]:
    """The grid and its fixed point, iterated from V = l until no node changes by ``tol`` or more."""
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
    grid = system.grid(tuple(shape))
    states = grid.states().reshape(-1, grid.ndim)
    margin = system.margin(states).reshape(grid.shape)
    successors = [system.step(states, np.full(len(states), u), dt) for u in system.controls]
    value = margin.copy()
    while True:
        best = np.max([interpolate(grid, value, x) for x in successors], axis=0).reshape(grid.shape)
        updated = (1.0 - gamma) * margin + gamma * np.minimum(margin, best)
        change = float(np.abs(updated - value).max())
        value = updated
        if change < tol:
            return grid, value


def accuracies(grid: Grid, value: np.ndarray, evaluation: Sequence[study.EvaluationSet]) -> list[float]:
    """Per evaluation set, the fraction of states whose sign (V >= 0: safe) matches the truth."""
    return [float(np.mean((interpolate(grid, value, e.states) >= 0) == e.safe)) for e in evaluation]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("system", choices=list(study.SYSTEMS))
    parser.add_argument("gammas", help="comma-separated discounts")
    parser.add_argument("--shape", required=True, help="grid nodes per axis, comma-separated")
    parser.add_argument("--ground-truth", type=Path, default=Path("results/appendix_a/ground_truth"))
    args = parser.parse_args(argv)
    system = study.SYSTEMS[args.system]
    shape = tuple(int(n) for n in args.shape.split(","))
    truth = study.load_or_solve_ground_truth(system, args.ground_truth)
    evaluation = study.make_evaluation_sets(system, truth)
    for gamma in (float(g) for g in args.gammas.split(",")):
        uniform, band = accuracies(*value_iteration(system, shape, gamma), evaluation)
        print(
            f"{args.system} {shape} gamma {gamma}: uniform {100 * uniform:.1f} %, band {100 * band:.1f} %",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
