"""The cost of the per-step hook of ``hjspar.solve`` (Ctrl-C check, time-step check).

Since the hook, the bindings take the GIL once per time step even without a progress callback.
This times many short solves of a small grid (a 2-D double integrator, where a step is a few
microseconds, the worst case for a per-step cost) and reports microseconds per time step, for
this checkout and, with ``--baseline DIR``, for another hjspar package (a copy of ``python/hjspar``
built before the change); the two run alternately in subprocesses, median of ``--repeats``.

    python bench/solve_hook_overhead.py --baseline /tmp/hjspar_before
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import sys, time
import numpy as np
import hjspar
from hjspar import _native

_native.core.set_threads(1)
nodes, horizon, solves = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
grid = hjspar.Grid([-2, -2], [2, 2], [nodes, nodes])
x, v = np.meshgrid(*grid.coordinate_vectors, indexing="ij")
l = (1.5 - np.abs(x)).astype(np.float32)
settings = hjspar.SolverSettings.with_accuracy("low")
model = hjspar.dynamics.DoubleIntegrator(1.0)
steps = 0
start = time.perf_counter()
for _ in range(solves):
    steps += hjspar.solve(settings, model, grid, l, horizon=horizon).info.steps
print((time.perf_counter() - start) / steps * 1e6)
"""


def _time(package_root: Path, args: argparse.Namespace) -> float:
    env = os.environ | {"PYTHONPATH": str(package_root), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(args.nodes), str(args.horizon), str(args.solves)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return float(out.stdout)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--baseline", type=Path, help="a folder holding another hjspar package")
    p.add_argument("--nodes", type=int, default=21, help="nodes per axis (default 21: 441 cells)")
    p.add_argument("--horizon", type=float, default=20.0, help="look-back seconds per solve")
    p.add_argument("--solves", type=int, default=20)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    here = Path(__file__).resolve().parents[1] / "python"
    runs: dict[str, list[float]] = {"this checkout": []}
    if args.baseline is not None:
        runs["baseline"] = []
    for _ in range(args.repeats):
        runs["this checkout"].append(_time(here, args))
        if args.baseline is not None:
            runs["baseline"].append(_time(args.baseline, args))
    medians = {name: statistics.median(times) for name, times in runs.items()}
    cells = args.nodes**2
    for name, median in medians.items():
        print(f"{name:14s} {median:8.3f} us per time step ({cells} cells), median of {args.repeats}")
    if args.baseline is not None:
        extra = medians["this checkout"] - medians["baseline"]
        ratio = medians["this checkout"] / medians["baseline"]
        print(f"difference     {extra:+8.3f} us per step ({ratio:.3f}x)")


if __name__ == "__main__":
    main()
