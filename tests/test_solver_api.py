"""Solver behaviour: horizons, convergence, threads, queries, value files, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar._native import core


def dubins_problem(n: int = 31, n_theta: int = 16) -> tuple[hjspar.Grid, np.ndarray]:
    grid = hjspar.Grid([-3, -3, -np.pi], [3, 3, np.pi], [n, n, n_theta], periodic_dims=(2,))
    xy = grid.states()
    return grid, np.hypot(xy[..., 0], xy[..., 1]) - 1.0


DUBINS = hjspar.dynamics.DubinsCar(1.0, 1.0)
VERY_HIGH = hjspar.SolverSettings.with_accuracy("very_high")


def test_with_accuracy_presets_match_hj_reachability() -> None:
    expect = {
        "low": ("first_order", 1),
        "medium": ("eno2", 2),
        "high": ("weno3", 3),
        "very_high": ("weno5", 3),
    }
    for name, (scheme, order) in expect.items():
        s = hjspar.SolverSettings.with_accuracy(name, cfl=0.5)
        assert (s.upwind_scheme, s.time_integrator_order, s.cfl) == (scheme, order, 0.5)
    with pytest.raises(ValueError, match="unknown accuracy"):
        hjspar.SolverSettings.with_accuracy("ultra")


def test_horizon_list_stacks_values_with_initial_values_first() -> None:
    grid, l = dubins_problem()
    value = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=[0.0, 0.5, 1.0])
    assert value.values.shape == (3, *grid.shape)
    np.testing.assert_array_equal(value.values[0], l.astype(np.float32))
    # An avoid value only falls as the horizon grows: exactly so with min(H, 0), up to the
    # scheme's dissipation with min(V, l).
    assert np.all(np.diff(value.values, axis=0) <= 0.02)
    monotone = hjspar.solve(
        hjspar.SolverSettings.with_accuracy("very_high", avoid="min_hamiltonian"),
        DUBINS,
        grid,
        l,
        horizon=[0.0, 0.5, 1.0],
    )
    assert np.all(np.diff(monotone.values, axis=0) <= 1e-6)  # up to float rounding
    single = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=1.0)
    # Not bit-equal: the list solve shortens one step to land on 0.5 s exactly.
    np.testing.assert_allclose(single.values, value.values[2], atol=0.02)


def test_convergence_stops_on_its_own_and_reports_it() -> None:
    grid, l = dubins_problem()
    value = hjspar.solve(VERY_HIGH, DUBINS, grid, l)
    assert value.info.stop_reason == "converged"
    assert value.info.last_change_rate < VERY_HIGH.convergence_tolerance
    assert 1.0 < value.info.final_time < 10.0
    capped = hjspar.solve(hjspar.SolverSettings.with_accuracy("very_high", max_horizon=0.3), DUBINS, grid, l)
    assert capped.info.stop_reason == "max_horizon"
    assert capped.info.final_time == pytest.approx(0.3)


def test_min_hamiltonian_mode_agrees_with_min_with_l() -> None:
    grid, l = dubins_problem()
    a = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=2.0)
    b = hjspar.solve(
        hjspar.SolverSettings.with_accuracy("very_high", avoid="min_hamiltonian"),
        DUBINS,
        grid,
        l,
        horizon=2.0,
    )
    # Two discretisations of the same variational inequality: close, not equal, on a coarse grid.
    diff = np.abs(a.values - b.values)[3:-3, 3:-3]
    assert diff.max() < 0.1 and diff.mean() < 0.005


def test_one_and_two_threads_give_identical_values() -> None:
    grid, l = dubins_problem()
    before = core.max_threads()
    try:
        core.set_threads(1)
        one = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=1.0).values
        core.set_threads(2)
        two = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=1.0).values
    finally:
        core.set_threads(before)
    np.testing.assert_array_equal(one, two)


def test_float64_on_request() -> None:
    grid, l = dubins_problem()
    v64 = hjspar.solve(
        hjspar.SolverSettings.with_accuracy("low", dtype="float64"), DUBINS, grid, l, horizon=0.5
    )
    v32 = hjspar.solve(hjspar.SolverSettings.with_accuracy("low"), DUBINS, grid, l, horizon=0.5)
    assert v64.values.dtype == np.float64 and v32.values.dtype == np.float32
    assert np.max(np.abs(v64.values - v32.values)) < 1e-4


def test_progress_callback_sees_every_step_and_can_cancel() -> None:
    grid, l = dubins_problem()
    times: list[float] = []

    def progress(tau: float, rate: float) -> bool:
        times.append(tau)
        return len(times) < 5

    value = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=2.0, progress=progress)
    assert value.info.stop_reason == "cancelled" and len(times) == 5
    assert times == sorted(times)


def test_interpolation_is_exact_at_nodes_and_nan_outside() -> None:
    grid = hjspar.Grid([0.0, -np.pi], [2.0, np.pi], [5, 8], periodic_dims=(1,))
    x, th = grid.coordinate_vectors
    values = (3 * x[:, None] + np.cos(th)[None, :]).astype(np.float32)
    value = hjspar.Value(values, grid, hjspar.dynamics.DoubleIntegrator(), VERY_HIGH)
    nodes = grid.states().reshape(-1, 2)
    np.testing.assert_allclose(value.interpolate(nodes), values.ravel(), atol=1e-6)
    # Linear in x, so the interpolant and gradient are exact along it; periodic in theta.
    q = np.array([[0.75, th[2]], [0.75, th[2] + 2 * np.pi], [2.5, 0.0], [-0.1, 0.0], [np.nan, 0.0]])
    out = value.interpolate(q)
    assert out[0] == pytest.approx(2.25 + np.cos(th[2]), abs=1e-6) and out[1] == pytest.approx(out[0])
    assert np.all(np.isnan(out[2:]))
    grad = value.gradient(q[:1])[0]
    assert grad[0] == pytest.approx(3.0, abs=1e-5)
    assert np.all(np.isnan(value.gradient(q[2:3])))


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    grid, l = dubins_problem()
    value = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=[0.0, 0.5])
    path = value.save(tmp_path / "dubins.npz")
    loaded = hjspar.load_value(path)
    np.testing.assert_array_equal(loaded.values, value.values)
    np.testing.assert_array_equal(loaded.times, value.times)
    assert loaded.grid == grid and loaded.dynamics == DUBINS and loaded.settings == VERY_HIGH
    assert loaded.info == value.info
    # Readable with numpy alone.
    with np.load(path) as raw:
        meta = json.loads(str(raw["metadata"]))
        assert meta["format"] == "hjspar.value" and meta["dynamics"]["model"] == "DubinsCar"
    car = hjspar.dynamics.KinematicCar(speed_bounds=(0.0, 60.0))
    assert hjspar.dynamics.dynamics_from_dict(car.to_dict()) == car
    assert not list(tmp_path.glob(".*.tmp")), "temporary files left behind"


def test_corrupt_value_files_are_rejected(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="not a readable hjspar value file"):
        hjspar.load_value(bad)
    grid, l = dubins_problem(11, 8)
    value = hjspar.solve(VERY_HIGH, DUBINS, grid, l, horizon=0.1)
    np.savez(
        tmp_path / "wrong.npz",
        values=value.values[:, :5],
        metadata=np.array(json.dumps(value.metadata())),
    )
    with pytest.raises(ValueError, match="shape"):
        hjspar.load_value(tmp_path / "wrong.npz")


class TestBadInput:
    grid, l = dubins_problem(11, 8)

    def test_mismatched_shapes(self) -> None:
        with pytest.raises(ValueError, match="shape"):
            hjspar.solve(VERY_HIGH, DUBINS, self.grid, self.l[:, :5], horizon=1.0)

    def test_wrong_dimension_for_the_model(self) -> None:
        with pytest.raises(ValueError, match="3 axes but KinematicCar has 4 states"):
            hjspar.solve(VERY_HIGH, hjspar.dynamics.KinematicCar(), self.grid, self.l)

    def test_non_finite_l(self) -> None:
        l = self.l.copy()
        l[3, 3, 3] = np.nan
        with pytest.raises(ValueError, match="non-finite"):
            hjspar.solve(VERY_HIGH, DUBINS, self.grid, l, horizon=1.0)

    @pytest.mark.parametrize("horizon", [-1.0, [0.5, 0.2], [], float("nan")])
    def test_bad_horizons(self, horizon) -> None:
        with pytest.raises(ValueError, match="horizon"):
            hjspar.solve(VERY_HIGH, DUBINS, self.grid, self.l, horizon=horizon)

    @pytest.mark.parametrize("cfl", [0.0, -0.5, 1.5])
    def test_cfl_outside_unit_interval(self, cfl: float) -> None:
        with pytest.raises(ValueError, match="cfl"):
            hjspar.SolverSettings.with_accuracy("low", cfl=cfl)

    def test_more_memory_than_the_machine_has(self) -> None:
        grid = hjspar.Grid([0, 0, 0], [1, 1, 1], [4000, 4000, 4000])
        huge = np.broadcast_to(np.float32(1.0), grid.shape)  # a view: nothing allocated
        with pytest.raises(ValueError, match="GiB"):
            hjspar.solve(VERY_HIGH, DUBINS, grid, huge, horizon=1.0)

    def test_bad_dynamics_parameters(self) -> None:
        with pytest.raises(ValueError, match="accel_bounds"):
            hjspar.dynamics.KinematicCar(accel_bounds=(3.0, -6.0))
        with pytest.raises(ValueError, match="max_accel"):
            _ = hjspar.dynamics.DoubleIntegrator(max_accel=-1.0).core

    def test_states_of_the_wrong_width(self) -> None:
        value = hjspar.solve(VERY_HIGH, DUBINS, self.grid, self.l, horizon=0.1)
        with pytest.raises(ValueError, match=r"\(N, 3\)"):
            value.interpolate(np.zeros((4, 2)))
