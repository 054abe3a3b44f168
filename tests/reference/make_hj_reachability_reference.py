"""Writes hj_reachability_reference.npz: hj_reachability's values for problems with a disturbance.

tests/test_solver_hj_reference.py solves the same problems with hjspar (ControlAffine for Air3D,
the built-in KinematicCar with its disturbance box) and compares. CI has no jax: this script runs
in the benchmark's environment (bench/setup_env.sh, or any venv with bench/requirements-hj.txt):

    JAX_PLATFORMS=cpu PYTHONPATH=python:bench bench/.venv/bin/python \
        tests/reference/make_hj_reachability_reference.py

Made with hj_reachability 0.7.0, jax 0.10.2 on the CPU. The problems (grid, l, model, scheme)
are defined here; the test imports them from this file without importing jax.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

OUT = Path(__file__).with_name("hj_reachability_reference.npz")
CFL = 0.75
HORIZON = 1.0
CAR_WHEELBASE, CAR_ACCEL, CAR_STEER = 3.0, (-6.0, 3.0), (-0.35, 0.35)
CAR_DISTURBANCE = ((-1.0, -0.05, -0.5), (0.5, 0.1, 0.5))  # (d_a, d_psi, w): lo, hi


@dataclasses.dataclass(frozen=True)
class Problem:
    model: str  # "air3d" | "car4d"
    preset: str
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic_dims: tuple[int, ...]

    @property
    def name(self) -> str:
        return f"{self.model}_{self.preset}"


def problems() -> list[Problem]:
    air3d = dict(lo=(-6.0, -10.0, 0.0), hi=(20.0, 10.0, 2 * math.pi), shape=(27, 21, 20), periodic_dims=(2,))
    car = dict(lo=(0.0, -10.0, 0.0, -math.pi), hi=(20.0, 10.0, 20.0, math.pi), shape=(9, 15, 9, 12))
    return [
        *(Problem("air3d", preset, **air3d) for preset in ("low", "very_high")),  # type: ignore[arg-type]
        *(Problem("car4d", preset, periodic_dims=(3,), **car) for preset in ("low", "very_high")),  # type: ignore[arg-type]
    ]


def coordinates(p: Problem) -> list[np.ndarray]:
    """Node coordinates as hjspar and hj_reachability place them (periodic axes exclude hi)."""
    out = []
    for k, n in enumerate(p.shape):
        periodic = k in p.periodic_dims
        out.append(p.lo[k] + (p.hi[k] - p.lo[k]) / (n if periodic else n - 1) * np.arange(n))
    return out


def failure_margin(p: Problem) -> np.ndarray:
    mesh = np.meshgrid(*coordinates(p), indexing="ij")
    if p.model == "air3d":
        margin = np.hypot(mesh[0], mesh[1]) - 5.0  # capture: the pursuer within 5 m
    else:
        margin = 6.0 - np.abs(mesh[1])  # the road |y| <= 6
    return margin.astype(np.float32)


def solve_hj(p: Problem) -> np.ndarray:
    import hj_reachability as hj
    import jax.numpy as jnp

    import hj_reachability_models as models

    boundary = tuple(
        hj.boundary_conditions.periodic if k in p.periodic_dims else hj.boundary_conditions.extrapolate
        for k in range(len(p.shape))
    )
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(jnp.array(p.lo), jnp.array(p.hi)), p.shape, boundary_conditions=boundary
    )
    for ours, theirs in zip(coordinates(p), grid.coordinate_vectors, strict=True):
        assert np.allclose(ours, np.asarray(theirs), atol=1e-5)
    if p.model == "air3d":
        dyn = models.Air3d()
    else:
        dyn = models.KinematicCar(CAR_WHEELBASE, CAR_ACCEL, CAR_STEER, CAR_DISTURBANCE)
    settings = hj.SolverSettings.with_accuracy(
        p.preset,
        artificial_dissipation_scheme=hj.artificial_dissipation.global_lax_friedrichs,
        hamiltonian_postprocessor=hj.solver.backwards_reachable_tube,
        CFL_number=CFL,
    )
    values = hj.solve(
        settings, dyn, grid, jnp.array([0.0, -HORIZON]), jnp.asarray(failure_margin(p)), progress_bar=False
    )
    return np.asarray(values[-1], dtype=np.float32)


def main() -> None:
    arrays = {p.name: solve_hj(p) for p in problems()}
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes): {', '.join(arrays)}")


if __name__ == "__main__":
    main()
