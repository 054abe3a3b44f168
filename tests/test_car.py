"""The two car models: the kinematic one is the HJ nominal model; the dynamic one is physical."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hjspar import dynamics, vehicle
from hjspar._native import core

sim = core.sim
SUBSTEPS = sim.CarParams().substeps


def nominal_rk4(state: np.ndarray, control: np.ndarray, steps: int) -> np.ndarray:
    """The HJ solver's nominal model integrated as the simulator claims to: RK4, v clamped at 0."""
    model = dynamics.KinematicCar(
        wheelbase=vehicle.WHEELBASE,
        accel_bounds=(vehicle.ACCEL_MIN, vehicle.ACCEL_MAX),
        steer_bounds=(-vehicle.MAX_STEER, vehicle.MAX_STEER),
        speed_bounds=(0.0, math.inf),
    )
    h = vehicle.CONTROL_PERIOD / SUBSTEPS
    x = state.astype(np.float64).copy()
    u = control[None, :]
    for _ in range(steps * SUBSTEPS):
        k1 = model.f(x[None], u)[0]
        k2 = model.f((x + 0.5 * h * k1)[None], u)[0]
        k3 = model.f((x + 0.5 * h * k2)[None], u)[0]
        k4 = model.f((x + h * k3)[None], u)[0]
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[2] = max(x[2], 0.0)
    x[3] = math.remainder(x[3], 2 * math.pi)
    return x


@pytest.mark.parametrize("action", [(0.4, 0.5), (-1.0, 1.0), (0.7, -0.3)])
def test_kinematic_car_is_the_nominal_model(action: tuple[float, float]) -> None:
    car = sim.Car("kinematic")
    car.reset(1.0, -2.0, 0.3, 8.0)
    out = car.rollout(np.tile(action, (20, 1)))
    control = vehicle.scale_action(np.array(action))[::-1]  # model order: (a, delta)
    expected = nominal_rk4(np.array([1.0, -2.0, 8.0, 0.3]), control, 20)
    np.testing.assert_allclose(out[-1], expected, atol=1e-9)


def test_kinematic_throttle_and_braking_follow_the_shared_constants() -> None:
    car = sim.Car("kinematic")
    car.reset(0.0, 0.0, 0.0, 0.0)
    car.rollout(np.tile([0.0, 1.0], (10, 1)))  # 1 s at full throttle
    assert car.state.speed == pytest.approx(vehicle.ACCEL_MAX)
    assert car.state.x == pytest.approx(0.5 * vehicle.ACCEL_MAX)
    car.rollout(np.tile([0.0, -1.0], (10, 1)))  # full braking: stops, never reverses
    assert car.state.speed == 0.0
    x_stop = car.state.x
    assert x_stop == pytest.approx(3.0 + 36.0 / (2 * -vehicle.ACCEL_MIN), abs=0.02)
    car.rollout(np.tile([0.0, -1.0], (5, 1)))
    assert car.state.x == x_stop


def test_dynamic_car_accelerates_brakes_and_stops_without_reversing() -> None:
    car = sim.Car()
    assert car.dynamics == "dynamic"
    car.reset(0.0, 0.0, 0.0, 0.0)
    out = car.rollout(np.tile([0.0, 1.0], (50, 1)))
    assert 20.0 < out[-1, 2] < 5.0 * vehicle.ACCEL_MAX + 1e-9  # lag, power and drag cost speed
    speeds = car.rollout(np.tile([0.0, -1.0], (40, 1)))[:, 2]
    decel = -np.diff(speeds) / vehicle.CONTROL_PERIOD
    assert decel.max() <= -vehicle.ACCEL_MIN + 1.0  # grip-limited, drag adds a little
    assert decel.max() > 8.0
    assert speeds[-1] == 0.0 and np.all(speeds >= 0)
    x_stop = car.state.x
    car.rollout(np.tile([0.5, -1.0], (10, 1)))  # braking at rest holds the car
    assert car.state.x == x_stop
    assert abs(out[-1, 1]) < 1e-9 and abs(out[-1, 3]) < 1e-9  # straight line stays straight


def test_dynamic_steering_actuator_lags_and_is_rate_limited() -> None:
    params = sim.CarParams()
    car = sim.Car("dynamic", params)
    car.reset(0.0, 0.0, 0.0, 15.0)
    car.step(1.0, 0.0)
    assert 0 < car.state.steer <= params.steer_rate_limit * vehicle.CONTROL_PERIOD + 1e-12
    car.rollout(np.tile([1.0, 0.0], (20, 1)))
    assert car.state.steer == pytest.approx(vehicle.MAX_STEER, rel=1e-3)


def test_dynamic_cornering_is_friction_limited() -> None:
    # Full lock at speed: the kinematic model would turn on 8.2 m; the tyres cannot hold that.
    car = sim.Car()
    car.reset(0.0, 0.0, 0.0, 25.0)
    car.rollout(np.tile([1.0, 0.0], (15, 1)))
    st = car.state
    params = car.params
    lateral = abs(st.ay)
    assert lateral < 2.5 * params.friction * 9.81  # bounded by grip (with downforce)
    kinematic_yaw_rate = st.speed * math.tan(vehicle.MAX_STEER) / vehicle.WHEELBASE
    assert abs(st.yaw_rate) < 0.8 * kinematic_yaw_rate


def test_dynamic_car_is_well_behaved_at_low_speed_and_deterministic() -> None:
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(3000, 2))
    results = []
    for _ in range(2):
        car = sim.Car()
        car.reset(0.0, 0.0, 0.0, 0.0)
        out = car.rollout(actions)
        results.append(out)
        assert np.all(np.isfinite(out))
        assert np.all(out[:, 2] >= 0)
        assert np.all(np.abs(out[:, 3]) <= math.pi + 1e-12)
    np.testing.assert_array_equal(results[0], results[1])


def test_dynamic_and_kinematic_agree_when_driving_gently() -> None:
    actions = np.tile([0.05, 0.1], (30, 1))
    cars = {name: sim.Car(name) for name in ("kinematic", "dynamic")}
    ends = {}
    for name, car in cars.items():
        car.reset(0.0, 0.0, 0.0, 5.0)
        ends[name] = car.rollout(actions)[-1]
    gap = np.hypot(*(ends["kinematic"][:2] - ends["dynamic"][:2]))
    assert gap < 1.5  # a few metres of lag and slip over 3 s and ~25 m, not a different car


def test_l2r_state_layout() -> None:
    car = sim.Car()
    car.reset(10.0, 20.0, 0.5, 12.0)
    car.rollout(np.tile([0.3, 0.4], (10, 1)))
    st = car.state
    s = car.l2r_state(track_id=2.0)
    assert s.shape == (30,) and s.dtype == np.float32
    assert s[0] == pytest.approx(st.steer / vehicle.MAX_STEER, rel=1e-6)
    assert s[1] == 1.0 and s[2] == 2.0
    assert np.hypot(s[3], s[4]) == pytest.approx(st.speed, rel=1e-5)
    assert s[5] == 0.0
    assert s[8] == pytest.approx(9.81)
    assert np.hypot(s[6], s[7]) == pytest.approx(np.hypot(st.ax, st.ay), rel=1e-5)
    assert s[11] == pytest.approx(st.yaw_rate, rel=1e-5)
    assert s[12] == pytest.approx(st.psi, rel=1e-6)
    assert s[15] == pytest.approx(st.x, rel=1e-6) and s[16] == pytest.approx(st.y, rel=1e-6)
    # Free-rolling wheels: the outer (right, in a left turn) wheels spin faster.
    assert s[19] > s[18] and s[21] > s[20]
    assert np.mean(s[20:22]) * car.params.wheel_radius == pytest.approx(st.vx, rel=1e-5)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        ((math.nan, 0.0), "steer"),
        ((0.0, math.inf), "accel"),
        ((1.5, 0.0), "steer"),
        ((0.0, -1.01), "accel"),
    ],
)
def test_bad_actions_raise_value_error_and_leave_the_car_alone(
    action: tuple[float, float], message: str
) -> None:
    car = sim.Car()
    car.reset(0.0, 0.0, 0.0, 5.0)
    with pytest.raises(ValueError, match=message):
        car.step(*action)
    assert car.state.x == 0.0 and car.state.time == 0.0


def test_bad_parameters_name_the_field() -> None:
    params = sim.CarParams()
    params.mass = -1.0
    with pytest.raises(ValueError, match=r"CarParams\.mass"):
        sim.Car("dynamic", params)
    with pytest.raises(ValueError, match="dynamics"):
        sim.Car("bicycle")
    with pytest.raises(ValueError, match="speed"):
        sim.Car().reset(0.0, 0.0, 0.0, -1.0)
