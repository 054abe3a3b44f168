"""The solver against closed-form safety values."""

from __future__ import annotations

import numpy as np
import pytest

import hjspar


def double_integrator_analytic(states: np.ndarray, max_accel: float = 1.0) -> np.ndarray:
    """Signed indicator of the safe set of x in [-1, 1] under |a| <= max_accel: positive iff the
    car can stop inside, i.e. x + v|v| / (2 a) in [-1, 1] and x in [-1, 1]."""
    x, v = states[..., 0], states[..., 1]
    stop = x + v * np.abs(v) / (2 * max_accel)
    return np.minimum(np.minimum(1 - stop, 1 + stop), 1 - np.abs(x))


def solve_double_integrator(n: int, accuracy: str = "very_high") -> tuple[hjspar.Grid, hjspar.Value]:
    grid = hjspar.Grid([-1.5, -2.0], [1.5, 2.0], [n, n])
    l = 1.0 - np.abs(grid.states()[..., 0])
    value = hjspar.solve(
        hjspar.SolverSettings.with_accuracy(accuracy),
        hjspar.dynamics.DoubleIntegrator(1.0),
        grid,
        l,
    )
    return grid, value


def far_from_boundary(grid: hjspar.Grid, analytic_sign: np.ndarray, cells: int = 2) -> np.ndarray:
    """Nodes whose (2 cells + 1)^2 neighbourhood has a single analytic sign."""
    pad = np.pad(analytic_sign, cells, mode="edge")
    same = np.ones_like(analytic_sign, dtype=bool)
    n0, n1 = analytic_sign.shape
    for di in range(2 * cells + 1):
        for dj in range(2 * cells + 1):
            same &= pad[di : di + n0, dj : dj + n1] == analytic_sign
    return same


@pytest.mark.parametrize("accuracy", ["low", "medium", "high", "very_high"])
def test_double_integrator_sign_matches_the_analytic_safe_set(accuracy: str) -> None:
    grid, value = solve_double_integrator(101, accuracy)
    assert value.info.converged
    truth = np.sign(double_integrator_analytic(grid.states()))
    mask = far_from_boundary(grid, truth)
    agreement = np.mean(np.sign(value.values[mask]) == truth[mask])
    assert agreement >= 0.995


def test_double_integrator_error_shrinks_under_refinement() -> None:
    errors = []
    for n in (41, 81, 161):
        grid, value = solve_double_integrator(n, "low")
        truth = double_integrator_analytic(grid.states())
        errors.append(np.mean(np.sign(value.values) != np.sign(truth)))
    assert errors[0] > errors[1] > errors[2]


def dubins_value_at(n_xy: int, n_theta: int, state: list[float], accuracy: str) -> float:
    grid = hjspar.Grid([-3, -3, -np.pi], [3, 3, np.pi], [n_xy, n_xy, n_theta], periodic_dims=(2,))
    xy = grid.states()
    l = np.hypot(xy[..., 0], xy[..., 1]) - 1.0
    value = hjspar.solve(
        hjspar.SolverSettings.with_accuracy(accuracy), hjspar.dynamics.DubinsCar(1.0, 1.0), grid, l
    )
    assert value.info.converged
    return float(value.interpolate(np.array([state]))[0])


def test_dubins_hard_turn_value_converges_to_the_closed_form() -> None:
    # Heading straight at the unit disk from (-2, 0): the best is a hard turn on a unit circle
    # centred at (-2, +-1), whose closest approach to the origin is sqrt(5) - 1.
    exact = np.sqrt(5.0) - 2.0
    coarse = dubins_value_at(41, 24, [-2.0, 0.0, 0.0], "very_high")
    fine = dubins_value_at(81, 48, [-2.0, 0.0, 0.0], "very_high")
    assert abs(coarse - exact) < 0.05
    assert abs(fine - exact) < abs(coarse - exact)
    assert abs(fine - exact) < 0.02


def test_dubins_value_far_from_the_obstacle_equals_l_when_heading_away() -> None:
    # Heading straight away from the disk, the distance only grows: V = l.
    v = dubins_value_at(41, 24, [2.0, 0.0, 0.0], "very_high")
    assert v == pytest.approx(1.0, abs=0.02)
