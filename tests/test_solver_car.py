"""The 4D kinematic car on a straight road: the optimal safe control keeps it on the road."""

from __future__ import annotations

import numpy as np
import pytest

import hjspar

ROAD_HALF_WIDTH = 6.0


@pytest.fixture(scope="module")
def road_value() -> hjspar.Value:
    grid = hjspar.Grid(
        [0.0, -10.0, 0.0, -np.pi], [20.0, 10.0, 20.0, np.pi], [11, 41, 21, 36], periodic_dims=(3,)
    )
    l = ROAD_HALF_WIDTH - np.abs(grid.states()[..., 1])
    dyn = hjspar.dynamics.KinematicCar(
        wheelbase=3.0,
        accel_bounds=(-6.0, 3.0),
        steer_bounds=(-0.35, 0.35),
        speed_bounds=(0.0, 20.0),
    )
    value = hjspar.solve(hjspar.SolverSettings.with_accuracy("very_high"), dyn, grid, l)
    assert value.info.converged
    return value


def simulate_safe_controller(
    value: hjspar.Value, states: np.ndarray, seconds: float, dt: float
) -> np.ndarray:
    """Closed loop under u*(x) held for dt, RK4; returns the worst |y| of each run."""
    grid, dyn = value.grid, value.dynamics
    x_lo, x_hi = grid.lo[0], grid.hi[0]
    worst = np.abs(states[:, 1]).copy()
    s = states.copy()
    for _ in range(round(seconds / dt)):
        u = value.optimal_control(s)
        assert np.all(np.isfinite(u)), "a state left the grid"
        k1 = dyn.f(s, u)
        k2 = dyn.f(s + 0.5 * dt * k1, u)
        k3 = dyn.f(s + 0.5 * dt * k2, u)
        k4 = dyn.f(s + dt * k3, u)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s[:, 0] = x_lo + np.mod(s[:, 0] - x_lo, x_hi - x_lo)  # the road does not depend on x
        s[:, 2] = np.clip(s[:, 2], 0.0, 20.0)
        worst = np.maximum(worst, np.abs(s[:, 1]))
    return worst


def test_safe_control_keeps_the_car_on_the_road(road_value: hjspar.Value, rng: np.random.Generator) -> None:
    margin = 0.5
    candidates = np.column_stack(
        [
            rng.uniform(0, 20, 4000),
            rng.uniform(-6, 6, 4000),
            rng.uniform(0, 20, 4000),
            rng.uniform(-np.pi, np.pi, 4000),
        ]
    )
    safe = candidates[road_value.interpolate(candidates) >= margin][:200]
    assert len(safe) == 200
    worst = simulate_safe_controller(road_value, safe, seconds=10.0, dt=0.02)
    assert np.all(worst <= ROAD_HALF_WIDTH), f"left the road: worst |y| = {worst.max():.3f}"


def test_unsafe_states_are_those_that_cannot_stop_turning(road_value: hjspar.Value) -> None:
    # Heading straight at the edge from 2 m away at 15 m/s: no steering saves it.
    doomed = np.array([[10.0, 4.0, 15.0, np.pi / 2]])
    # Parallel to the road, centred: safe with lots of margin.
    cruising = np.array([[10.0, 0.0, 15.0, 0.0]])
    assert road_value.interpolate(doomed)[0] < 0
    assert road_value.interpolate(cruising)[0] > 5.0


def test_optimal_control_follows_equation_7(road_value: hjspar.Value) -> None:
    # Drifting towards the left edge (psi > 0): steer right (delta_min), and brake.
    u = road_value.optimal_control(np.array([[10.0, 3.0, 15.0, 0.6]]))[0]
    assert u[1] == pytest.approx(-0.35)
    assert u[0] == pytest.approx(-6.0)
