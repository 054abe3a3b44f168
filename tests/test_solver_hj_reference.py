"""hjspar against hj_reachability on problems with a disturbance (the reference arrays were made
by tests/reference/make_hj_reachability_reference.py; CI has no jax)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar.dynamics import ControlAffine

sys.path.insert(0, str(Path(__file__).parent / "reference"))
import make_hj_reachability_reference as ref  # noqa: E402

PROBLEMS = {p.name: p for p in ref.problems()}
TOLERANCE = {"low": 1e-5, "very_high": 1e-3}  # measured: 3e-6 and 2.6e-4 at most


def air3d(evader_speed: float = 5.0, pursuer_speed: float = 5.0, pursuer_turns: bool = True) -> ControlAffine:
    """Relative state (x, y, psi) of the pursuer seen by the evader; the evader's turn rate is the
    control (|u| <= 1, maximises), the pursuer's the disturbance (|d| <= 1, minimises)."""

    def f(s: np.ndarray) -> np.ndarray:
        psi = s[..., 2]
        return np.stack(
            [-evader_speed + pursuer_speed * np.cos(psi), pursuer_speed * np.sin(psi), 0 * psi], -1
        )

    def G(s: np.ndarray) -> np.ndarray:
        return np.stack([s[..., 1], -s[..., 0], -np.ones(s.shape[:-1])], axis=-1)[..., None]

    if not pursuer_turns:
        return ControlAffine(f, G, control_bounds=([-1.0], [1.0]))
    H = lambda s: np.array([[0.0], [0.0], [1.0]])  # noqa: E731
    return ControlAffine(f, G, H, control_bounds=([-1.0], [1.0]), disturbance_bounds=([-1.0], [1.0]))


def solve(p: ref.Problem, disturbed: bool = True) -> np.ndarray:
    grid = hjspar.Grid(p.lo, p.hi, p.shape, periodic_dims=p.periodic_dims)
    if p.model == "air3d":
        model: hjspar.dynamics.Dynamics = air3d(pursuer_turns=disturbed)
    elif not disturbed:
        model = hjspar.dynamics.KinematicCar(ref.CAR_WHEELBASE, ref.CAR_ACCEL, ref.CAR_STEER)
    else:
        (a_lo, y_lo, w_lo), (a_hi, y_hi, w_hi) = ref.CAR_DISTURBANCE
        model = hjspar.dynamics.KinematicCar(
            ref.CAR_WHEELBASE,
            ref.CAR_ACCEL,
            ref.CAR_STEER,
            accel_disturbance=(a_lo, a_hi),
            yaw_rate_disturbance=(y_lo, y_hi),
            lateral_velocity_disturbance=(w_lo, w_hi),
        )
    settings = hjspar.SolverSettings.with_accuracy(
        p.preset, dissipation="global", cfl=ref.CFL, avoid="min_hamiltonian", dtype="float32"
    )
    return hjspar.solve(settings, model, grid, ref.failure_margin(p), horizon=ref.HORIZON).values


def interior(shape: tuple[int, ...], periodic: tuple[int, ...], cells: int = 3) -> tuple[slice, ...]:
    return tuple(slice(None) if k in periodic else slice(cells, n - cells) for k, n in enumerate(shape))


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_values_match_hj_reachability(name: str) -> None:
    p = PROBLEMS[name]
    theirs = np.load(Path(ref.__file__).with_name("hj_reachability_reference.npz"))[name]
    ours = solve(p)
    assert ours.shape == theirs.shape
    inside = interior(p.shape, p.periodic_dims)
    # The same scheme: agreement to float32 round-off (as the WENO weights amplify it, see
    # test_solver_disturbance), far below the schemes' discretisation error.
    tolerance = TOLERANCE[p.preset]
    assert np.max(np.abs(ours[inside] - theirs[inside])) < tolerance
    # The disturbance matters: without it the values are far from hj_reachability's.
    assert np.max(np.abs(solve(p, disturbed=False)[inside] - theirs[inside])) > 100 * tolerance
