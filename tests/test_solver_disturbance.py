"""Disturbances (max over controls, min over disturbances) and models from NumPy (ControlAffine)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar._native import core
from hjspar.dynamics import ControlAffine

sys.path.insert(0, str(Path(__file__).parent / "reference"))
import make_kinematic_car_reference as car_reference  # noqa: E402

from test_solver_analytic import double_integrator_analytic, far_from_boundary  # noqa: E402

WHEELBASE = 3.0
ACCEL, STEER = (-6.0, 3.0), (-0.35, 0.35)
TAN_STEER = ([ACCEL[0], math.tan(STEER[0])], [ACCEL[1], math.tan(STEER[1])])


# --- the built-in car's disturbance -------------------------------------------------------


@pytest.mark.parametrize("case", sorted(car_reference.CASES))
def test_zero_disturbance_keeps_the_values_bit_for_bit(case: str) -> None:
    reference = np.load(Path(car_reference.__file__).with_name("kinematic_car_reference.npz"))[case]
    zero = (0.0, 0.0)
    for values in (
        car_reference.solve_case(case),
        car_reference.solve_case(
            case, accel_disturbance=zero, yaw_rate_disturbance=zero, lateral_velocity_disturbance=zero
        ),
    ):
        assert values.dtype == reference.dtype
        assert values.tobytes() == reference.tobytes()


def test_a_nominal_cars_dict_is_unchanged_and_a_disturbed_one_round_trips() -> None:
    nominal = hjspar.dynamics.KinematicCar()
    assert set(nominal.to_dict()["params"]) == {"wheelbase", "accel_bounds", "steer_bounds", "speed_bounds"}
    robust = hjspar.dynamics.KinematicCar(
        accel_disturbance=(-1.0, 0.5), lateral_velocity_disturbance=(-0.3, 0.3)
    )
    assert hjspar.dynamics.dynamics_from_dict(robust.to_dict()) == robust
    assert robust.to_dict()["params"]["accel_disturbance"] == [-1.0, 0.5]


def test_disturbance_bounds_are_checked() -> None:
    with pytest.raises(ValueError, match="KinematicCar.yaw_rate_disturbance"):
        hjspar.dynamics.KinematicCar(yaw_rate_disturbance=(0.2, -0.2))
    with pytest.raises(ValueError, match="KinematicCar.accel_disturbance: expected finite"):
        hjspar.dynamics.KinematicCar(accel_disturbance=(-math.inf, 0.0))


def car_grid() -> tuple[hjspar.Grid, np.ndarray]:
    grid = hjspar.Grid(
        [0.0, -10.0, 0.0, -np.pi], [20.0, 10.0, 20.0, np.pi], [11, 21, 11, 18], periodic_dims=(3,)
    )
    return grid, 6.0 - np.abs(grid.states()[..., 1])


def car_f(x: np.ndarray) -> np.ndarray:
    v, psi = x[..., 2], x[..., 3]
    return np.stack([v * np.cos(psi), v * np.sin(psi), 0 * v, 0 * v], axis=-1)


def car_G(x: np.ndarray) -> np.ndarray:  # controls (a, tan(delta))
    g = np.zeros((*x.shape[:-1], 4, 2))
    g[..., 2, 0] = 1.0
    g[..., 3, 1] = x[..., 2] / WHEELBASE
    return g


def car_H(x: np.ndarray) -> np.ndarray:  # disturbances (d_a, d_psi, w)
    h = np.zeros((*x.shape[:-1], 4, 3))
    h[..., 0, 2] = -np.sin(x[..., 3])
    h[..., 1, 2] = np.cos(x[..., 3])
    h[..., 2, 0] = 1.0
    h[..., 3, 1] = 1.0
    return h


DISTURBANCE = {
    "accel_disturbance": (-1.0, 0.5),
    "yaw_rate_disturbance": (-0.05, 0.1),
    "lateral_velocity_disturbance": (-0.5, 0.5),
}


@pytest.mark.parametrize("accuracy", ["low", "very_high"])
def test_the_disturbed_car_is_the_same_as_its_control_affine_form(accuracy: str) -> None:
    grid, l = car_grid()
    car = hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER, **DISTURBANCE)
    boxes = list(DISTURBANCE.values())
    affine = ControlAffine(
        car_f,
        car_G,
        car_H,
        control_bounds=TAN_STEER,
        disturbance_bounds=([b[0] for b in boxes], [b[1] for b in boxes]),
    )
    settings = hjspar.SolverSettings.with_accuracy(accuracy, dtype="float64")
    robust = hjspar.solve(settings, car, grid, l, horizon=1.0)
    np.testing.assert_allclose(
        hjspar.solve(settings, affine, grid, l, horizon=1.0).values, robust.values, atol=1e-10
    )
    # The disturbance only takes value away, and noticeably so.
    nominal = hjspar.solve(
        settings, hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER), grid, l, horizon=1.0
    )
    assert np.all(robust.values <= nominal.values)
    assert np.min(robust.values - nominal.values) < -0.3
    # The point queries agree too.
    states = grid.states().reshape(-1, 4)[::37]
    costates = np.random.default_rng(0).normal(size=states.shape)
    np.testing.assert_allclose(
        car.hamiltonian(states, costates), affine.hamiltonian(states, costates), atol=1e-12
    )
    np.testing.assert_array_equal(
        car.worst_disturbance(states, costates), affine.worst_disturbance(states, costates)
    )


PER_SPEED = {
    "accel_disturbance_per_speed": (-0.05, 0.02),
    "yaw_rate_disturbance_per_speed": (-0.01, 0.02),
    "lateral_velocity_disturbance_per_speed": (-0.03, 0.03),
}


@pytest.mark.parametrize("accuracy", ["low", "very_high"])
def test_bounds_that_grow_with_speed_are_the_control_affine_car_with_h_times_v(accuracy: str) -> None:
    # d in |v| [lo, hi] is d = v e with e in [lo, hi] on this grid (v >= 0): H's columns times v.
    grid, l = car_grid()
    car = hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER, **PER_SPEED)
    assert car.disturbance_box(10.0) == ((-0.5, 0.2), (-0.1, 0.2), (-0.3, 0.3))
    boxes = list(PER_SPEED.values())
    affine = ControlAffine(
        car_f,
        car_G,
        lambda x: car_H(x) * x[..., 2, None, None],
        control_bounds=TAN_STEER,
        disturbance_bounds=([b[0] for b in boxes], [b[1] for b in boxes]),
    )
    settings = hjspar.SolverSettings.with_accuracy(accuracy, dtype="float64")
    robust = hjspar.solve(settings, car, grid, l, horizon=1.0)
    np.testing.assert_allclose(
        hjspar.solve(settings, affine, grid, l, horizon=1.0).values, robust.values, atol=1e-10
    )
    nominal = hjspar.solve(
        settings, hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER), grid, l, horizon=1.0
    )
    assert np.min(robust.values - nominal.values) < -0.1
    states = grid.states().reshape(-1, 4)[::37]
    costates = np.random.default_rng(1).normal(size=states.shape)
    np.testing.assert_allclose(
        car.hamiltonian(states, costates), affine.hamiltonian(states, costates), atol=1e-12
    )
    np.testing.assert_allclose(
        car.worst_disturbance(states, costates),
        affine.worst_disturbance(states, costates) * states[:, 2:3],
        atol=1e-12,
    )
    assert dynamics_round_trip(car) == car


def dynamics_round_trip(car: hjspar.dynamics.KinematicCar) -> hjspar.dynamics.Dynamics:
    d = car.to_dict()
    assert d["params"]["yaw_rate_disturbance_per_speed"] == [-0.01, 0.02]
    assert "accel_disturbance" not in d["params"]  # zero boxes stay out of the dict
    return hjspar.dynamics.dynamics_from_dict(d)


def test_an_accel_error_does_not_set_a_braked_car_at_rest_rolling() -> None:
    car = hjspar.dynamics.KinematicCar(
        WHEELBASE, ACCEL, STEER, speed_bounds=(0.0, 20.0), accel_disturbance=(-1.0, 2.0)
    )
    rest, moving, brake = (
        np.array([[0.0, 0.0, 0.0, 0.0]]),
        np.array([[0.0, 0.0, 5.0, 0.0]]),
        [[ACCEL[0], 0.0]],
    )
    assert car.f(rest, brake, [[2.0, 0.0, 0.0]])[0, 2] == 0.0
    assert car.f(moving, brake, [[2.0, 0.0, 0.0]])[0, 2] == ACCEL[0] + 2.0
    slower = np.array([[0.0, 0.0, -1.0, 0.0]])  # dV/dv < 0: the disturbance would push the speed up
    assert car.hamiltonian(rest, slower)[0] == 0.0  # at rest: neither the brake nor d_a moves it
    assert car.hamiltonian(moving, slower)[0] == pytest.approx(-ACCEL[0] - 2.0)
    np.testing.assert_array_equal(car.worst_disturbance(rest, slower), [[0.0, 0.0, 0.0]])


def test_worst_disturbance_pushes_the_car_off_the_road() -> None:
    grid, l = car_grid()
    car = hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER, **DISTURBANCE)
    value = hjspar.solve(hjspar.SolverSettings.with_accuracy("very_high"), car, grid, l, horizon=1.0)
    # Near the left edge (y = 3), heading along the road at 10 m/s: the slip pushes left (+y).
    d = value.worst_disturbance(np.array([[10.0, 3.0, 10.0, 0.0], [10.0, -3.0, 10.0, 0.0]]))
    assert d[0, 2] == pytest.approx(0.5) and d[1, 2] == pytest.approx(-0.5)
    # d_a and d_psi take the side that lowers V: against the sign of dV/dv and dV/dpsi.
    states = np.array([[10.0, 3.0, 15.0, 0.6], [10.0, -4.0, 8.0, -0.8], [10.0, 1.0, 12.0, 2.0]])
    grad, worst = value.gradient(states), value.worst_disturbance(states)
    for k, (lo, hi) in ((2, DISTURBANCE["accel_disturbance"]), (3, DISTURBANCE["yaw_rate_disturbance"])):
        np.testing.assert_array_equal(worst[:, k - 2], np.where(grad[:, k] >= 0, lo, hi))
    assert len({tuple(row) for row in worst}) > 1
    assert np.all(np.isnan(value.worst_disturbance(np.array([[10.0, 30.0, 10.0, 0.0]]))))
    state, u = np.array([[10.0, 3.0, 10.0, 0.0]]), np.array([[0.0, 0.0]])
    np.testing.assert_allclose(car.f(state, u, [[-1.0, 0.1, 0.5]]), [[10.0, 0.5, -1.0, 0.1]], atol=1e-12)
    np.testing.assert_allclose(car.f(state, u), [[10.0, 0.0, 0.0, 0.0]], atol=1e-12)


# --- closed forms ---------------------------------------------------------------------------


def test_a_disturbance_that_cancels_part_of_the_control_reduces_its_authority() -> None:
    # x' = v, v' = u + d, |u| <= 1, |d| <= 0.4: the value is the double integrator's with |a| <= 0.6.
    grid = hjspar.Grid([-1.5, -2.0], [1.5, 2.0], [101, 101])
    l = 1.0 - np.abs(grid.states()[..., 0])
    model = ControlAffine(
        lambda x: np.stack([x[..., 1], 0 * x[..., 1]], axis=-1),
        lambda x: np.array([[0.0], [1.0]]),
        lambda x: np.array([[0.0], [1.0]]),
        control_bounds=([-1.0], [1.0]),
        disturbance_bounds=([-0.4], [0.4]),
    )
    settings = hjspar.SolverSettings.with_accuracy("very_high")
    value = hjspar.solve(settings, model, grid, l)
    assert value.info.converged
    truth = np.sign(double_integrator_analytic(grid.states(), max_accel=0.6))
    mask = far_from_boundary(grid, truth)
    assert np.mean(np.sign(value.values[mask]) == truth[mask]) >= 0.995
    # ... and not the undisturbed one: |a| <= 1 keeps many more states safe.
    undisturbed = np.sign(double_integrator_analytic(grid.states(), max_accel=1.0))
    assert np.mean(np.sign(value.values[mask]) != undisturbed[mask]) > 0.05
    reduced = hjspar.solve(settings, hjspar.dynamics.DoubleIntegrator(0.6), grid, l)
    assert np.max(np.abs(value.values - reduced.values)) < 0.01  # the schemes' dissipation differs


# --- ControlAffine against the built-in models ------------------------------------------------


def dubins_affine() -> ControlAffine:
    def f(x: np.ndarray) -> np.ndarray:
        return np.stack([np.cos(x[..., 2]), np.sin(x[..., 2]), 0 * x[..., 2]], axis=-1)

    return ControlAffine(f, lambda x: np.array([[0.0], [0.0], [1.0]]), control_bounds=([-1.0], [1.0]))


@pytest.mark.parametrize("accuracy", ["low", "medium", "high", "very_high"])
def test_dubins_as_control_affine_gets_the_built_in_values(accuracy: str) -> None:
    grid = hjspar.Grid([-3, -3, -np.pi], [3, 3, np.pi], [31, 31, 16], periodic_dims=(2,))
    l = np.hypot(grid.states()[..., 0], grid.states()[..., 1]) - 1.0
    settings = hjspar.SolverSettings.with_accuracy(accuracy)
    built_in = hjspar.solve(settings, hjspar.dynamics.DubinsCar(1.0, 1.0), grid, l, horizon=1.5)
    affine = hjspar.solve(settings, dubins_affine(), grid, l, horizon=1.5)
    assert affine.values.dtype == np.float32
    assert affine.info.steps == built_in.info.steps
    np.testing.assert_allclose(affine.values, built_in.values, rtol=0, atol=1e-5)


def test_the_first_order_plane_sweep_agrees_with_the_line_sweep_on_a_torus() -> None:
    # At first order the built-in Dubins car is swept by (y, theta) planes, ControlAffine by lines
    # (cpp/solver/src/plane_sweep.hpp). Every axis periodic wraps every neighbour, and a plane of
    # 101 x 41 nodes (more than 4096) is split in two pieces that both threads may take.
    grid = hjspar.Grid([-3, -3, -np.pi], [3, 3, np.pi], [9, 101, 41], periodic_dims=(0, 1, 2))
    l = np.hypot(grid.states()[..., 0] - 0.5, grid.states()[..., 1]) - 1.0
    settings = hjspar.SolverSettings.with_accuracy("low")
    before = core.max_threads()
    try:
        core.set_threads(1)
        one = hjspar.solve(settings, hjspar.dynamics.DubinsCar(1.0, 1.0), grid, l, horizon=1.0)
        core.set_threads(2)
        two = hjspar.solve(settings, hjspar.dynamics.DubinsCar(1.0, 1.0), grid, l, horizon=1.0)
        affine = hjspar.solve(settings, dubins_affine(), grid, l, horizon=1.0)
    finally:
        core.set_threads(before)
    np.testing.assert_array_equal(one.values, two.values)
    assert affine.info.steps == one.info.steps
    np.testing.assert_allclose(affine.values, one.values, rtol=0, atol=1e-5)


@pytest.mark.parametrize("accuracy", ["low", "medium", "high", "very_high"])
def test_the_car_as_control_affine_gets_the_built_in_values(accuracy: str) -> None:
    # float32: to 1e-5 of the value's range (16 m here). The scheme itself moves this much under
    # rounding: a one-ulp change of l moves the built-in's very_high values by up to 1e-4.
    grid, l = car_grid()
    car = hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER)
    affine = ControlAffine(car_f, car_G, control_bounds=TAN_STEER)
    settings = hjspar.SolverSettings.with_accuracy(accuracy)
    built_in = hjspar.solve(settings, car, grid, l, horizon=1.0)
    ours = hjspar.solve(settings, affine, grid, l, horizon=1.0)
    scale = float(np.max(np.abs(built_in.values)))
    np.testing.assert_allclose(ours.values, built_in.values, rtol=0, atol=1e-5 * scale)
    states = np.array([[10.0, 3.0, 15.0, 0.6], [10.0, -2.0, 5.0, -0.3], [10.0, 30.0, 5.0, 0.0]])
    u_built_in, u_ours = built_in.optimal_control(states), ours.optimal_control(states)
    np.testing.assert_allclose(np.arctan(u_ours[:2, 1]), u_built_in[:2, 1])  # ours steers in tan(delta)
    np.testing.assert_allclose(u_ours[:2, 0], u_built_in[:2, 0])
    assert np.all(np.isnan(u_ours[2]))
    np.testing.assert_allclose(ours.gradient(states[:2]), built_in.gradient(states[:2]), atol=1e-3)


@pytest.mark.parametrize("accuracy", ["low", "high", "very_high"])
def test_the_car_as_control_affine_in_float64_is_the_same_scheme(accuracy: str) -> None:
    # (Not ENO2: its choice between equal curvatures flips under rounding.)
    grid, l = car_grid()
    settings = hjspar.SolverSettings.with_accuracy(accuracy, dtype="float64")
    built_in = hjspar.solve(
        settings, hjspar.dynamics.KinematicCar(WHEELBASE, ACCEL, STEER), grid, l, horizon=1.0
    )
    ours = hjspar.solve(settings, ControlAffine(car_f, car_G, control_bounds=TAN_STEER), grid, l, horizon=1.0)
    np.testing.assert_allclose(ours.values, built_in.values, rtol=0, atol=1e-10)


# --- bad models get one-line errors -------------------------------------------------------------


def small_problem() -> tuple[hjspar.Grid, np.ndarray]:
    grid = hjspar.Grid([-3, -3, -np.pi], [3, 3, np.pi], [9, 9, 8], periodic_dims=(2,))
    return grid, np.hypot(grid.states()[..., 0], grid.states()[..., 1]) - 1.0


def solve_small(model: ControlAffine) -> hjspar.Value:
    grid, l = small_problem()
    return hjspar.solve(hjspar.SolverSettings.with_accuracy("low"), model, grid, l, horizon=0.2)


def test_bad_functions_are_named() -> None:
    f = dubins_affine()._f
    G = lambda x: np.array([[0.0], [0.0], [1.0]])  # noqa: E731
    with pytest.raises(TypeError, match="ControlAffine: G must be a function of states"):
        ControlAffine(f, 3.0, control_bounds=([-1.0], [1.0]))  # type: ignore[arg-type]
    wrong = ControlAffine(f, lambda x: np.zeros((len(x), 3, 2)), control_bounds=([-1.0], [1.0]))
    with pytest.raises(
        ValueError, match=r"ControlAffine: G returned shape \(\d+, 3, 2\) .* expected \(\d+, 3, 1\)"
    ):
        solve_small(wrong)
    nan = ControlAffine(lambda x: np.where(x[..., :1] > 2.5, np.nan, f(x)), G, control_bounds=([-1.0], [1.0]))
    with pytest.raises(ValueError, match=r"ControlAffine: f is not finite \(NaN or inf\) at state \[3\.0"):
        solve_small(nan)
    with pytest.raises(ValueError, match="ControlAffine: f returned dtype"):
        solve_small(ControlAffine(lambda x: np.full(x.shape, "a"), G, control_bounds=([-1.0], [1.0])))


def test_bad_bounds_and_grids_are_named() -> None:
    f, G = dubins_affine()._f, dubins_affine()._G
    with pytest.raises(ValueError, match="ControlAffine: control_bounds: expected"):
        ControlAffine(f, G, control_bounds=([1.0], [-1.0]))
    with pytest.raises(ValueError, match="ControlAffine: control_bounds: expected"):
        ControlAffine(f, G, control_bounds=([-1.0, 0.0], [1.0]))
    with pytest.raises(ValueError, match="ControlAffine: control_bounds is required"):
        ControlAffine(f, G)
    with pytest.raises(ValueError, match="H and disturbance_bounds go together"):
        ControlAffine(f, G, G, control_bounds=([-1.0], [1.0]))
    with pytest.raises(ValueError, match="disturbance_bounds: expected"):
        ControlAffine(f, G, G, control_bounds=([-1.0], [1.0]), disturbance_bounds=([np.nan], [1.0]))
    named = ControlAffine(f, G, control_bounds=([-1.0], [1.0]), state_names=("x", "y"))
    with pytest.raises(ValueError, match="the grid has 3 axes but the ControlAffine model has"):
        solve_small(named)
    grid6 = hjspar.Grid([0.0] * 6, [1.0] * 6, [3] * 6)
    with pytest.raises(ValueError, match="ControlAffine models may have 1 to 5 states"):
        hjspar.solve(hjspar.SolverSettings(), dubins_affine(), grid6, np.ones(grid6.shape))


def test_memory_for_the_samples_is_checked_first(monkeypatch: pytest.MonkeyPatch) -> None:
    grid, l = small_problem()
    model = dubins_affine()
    assert model.sample_bytes(grid) == 3 * 2 * (grid.size + 8) * 4
    monkeypatch.setattr(hjspar.solver, "available_memory_bytes", lambda: 2 * grid.size * 4)
    with pytest.raises(ValueError, match="GiB of it for the samples of f, G and H"):
        hjspar.solve(hjspar.SolverSettings(), model, grid, l)


def test_control_affine_values_cannot_be_saved(tmp_path: Path) -> None:
    value = solve_small(dubins_affine())
    with pytest.raises(TypeError, match="ControlAffine: its f, G and H are Python code"):
        value.save(tmp_path / "v.npz")
    assert not (tmp_path / "v.npz").exists()
