"""L2R metrics on hand-computed trajectories: a straight line, a circle, a stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hjspar import metrics

DT = 0.1
G = metrics.GRAVITY


def square_loop(side: float = 400.0, spacing: float = 0.5) -> np.ndarray:
    """A closed square centreline whose bottom edge lies on y = 0 from x = 0 to `side`."""
    t = np.arange(0.0, side, spacing)
    edges = [
        np.stack([t, np.zeros_like(t)], 1),
        np.stack([np.full_like(t, side), t], 1),
        np.stack([side - t, np.full_like(t, side)], 1),
        np.stack([np.zeros_like(t), side - t], 1),
    ]
    return np.concatenate(edges)


def circle(radius: float, count: int, phase: float = 0.0) -> np.ndarray:
    a = phase + np.arange(count) * 2 * np.pi / count
    return radius * np.stack([np.cos(a), np.sin(a)], 1)


def straight_run(n: int = 100, speed: float = 10.0, offset: float = 2.0) -> dict:
    x = 50.0 + speed * DT * np.arange(1, n + 1)
    return {
        "positions": np.stack([x, np.full(n, offset)], 1),
        "start_position": np.array([50.0, offset]),
        "accelerations": np.tile([0.0, 0.0, G], (n, 1)),
    }


def test_straight_line_speed_duration_completion_and_displacement() -> None:
    run = straight_run()
    m = metrics.episode_metrics(
        run["positions"],
        dt=DT,
        corners_off=np.zeros(100),
        accelerations=run["accelerations"],
        distance_covered_m=100.0,
        lap_length_m=1600.0,
        centreline=square_loop(),
        start_position=run["start_position"],
    )
    assert set(m) == set(metrics.METRIC_KEYS)
    assert m["ED"] == pytest.approx(10.0)
    assert m["AATS"] == pytest.approx(36.0)  # 100 m in 10 s
    assert m["ECP"] == pytest.approx(100.0 * 100.0 / 1600.0)
    assert m["ADE"] == pytest.approx(2.0)  # 2 m left of the bottom edge all along
    assert m["TrA"] == pytest.approx(1.0)
    assert math.isnan(m["TrE"])  # a straight path has no curvature
    assert math.isnan(m["MS"])  # no acceleration at all: the dimensionless jerk is undefined


def test_admissibility_counts_corners_times_duration() -> None:
    run = straight_run()
    corners = np.zeros(100)
    corners[:25] = 2  # two corners off for a quarter of the episode
    m = metrics.episode_metrics(
        run["positions"],
        dt=DT,
        corners_off=corners,
        accelerations=run["accelerations"],
        distance_covered_m=100.0,
        lap_length_m=1600.0,
        centreline=square_loop(),
    )
    assert m["TrA"] == pytest.approx(1.0 - math.sqrt(0.5))
    # Without the start sample the path is 99 steps long over the same 10 s.
    assert m["AATS"] == pytest.approx(99.0 / 10.0 * 3.6)


def test_circle_efficiency_is_the_ratio_of_curvatures() -> None:
    centreline = circle(50.0, 628)
    inner = circle(25.0, 400)
    same = circle(50.0, 400, phase=0.3)
    kwargs = {
        "dt": DT,
        "corners_off": np.zeros(400),
        "accelerations": np.tile([0.0, 0.0, G], (400, 1)),
        "distance_covered_m": 50.0,
        "lap_length_m": 2 * np.pi * 50.0,
        "centreline": centreline,
    }
    # Central differences give 1/R two samples in from the ends (np.gradient is one-sided there).
    assert metrics.episode_metrics(same, **kwargs)["TrE"] == pytest.approx(1.0, rel=0.05)
    assert metrics.episode_metrics(inner, **kwargs)["TrE"] == pytest.approx(0.5, rel=0.05)
    assert metrics.path_curvature(same)[2:-2] == pytest.approx(np.full(396, 1 / 50.0), rel=1e-3)
    assert metrics.episode_metrics(inner, **kwargs)["ADE"] == pytest.approx(25.0, rel=1e-3)


def test_stop_smoothness_and_speed() -> None:
    # Braking at 4 m/s^2 from 10 m/s: stopped after 2.5 s (25 steps), then 25 steps at rest.
    t = DT * np.arange(1, 51)
    x = np.where(t <= 2.5, 10.0 * t - 2.0 * t**2, 12.5)
    positions = np.stack([x, np.zeros(50)], 1)
    accel = np.zeros((50, 3))
    accel[:, 2] = G
    accel[:25, 0] = -4.0
    m = metrics.episode_metrics(
        positions,
        dt=DT,
        corners_off=np.zeros(50),
        accelerations=accel,
        distance_covered_m=12.5,
        lap_length_m=1600.0,
        centreline=square_loop(),
        start_position=np.zeros(2),
    )
    assert m["AATS"] == pytest.approx(12.5 / 5.0 * 3.6)
    # One jump of a = |(-4, 0, g)| - g: ln(D / a^2 * (a / dt)^2 * dt) = ln(D / dt) = ln(N).
    assert m["MS"] == pytest.approx(math.log(50.0))
    assert m["ECP"] == pytest.approx(100 * 12.5 / 1600.0)


def test_per_km_rates() -> None:
    assert metrics.interventions_per_km(3, 1500.0) == pytest.approx(2.0)
    assert metrics.violations_per_km(1, 4000.0) == pytest.approx(0.25)
    assert metrics.violations_per_km(0, 0.0) == 0.0  # nothing counted: 0 per km, however far
    assert math.isnan(metrics.interventions_per_km(2, 0.0))  # counted over no distance: undefined
    with pytest.raises(ValueError, match="interventions"):
        metrics.interventions_per_km(-1, 10.0)


def test_bad_inputs_name_the_argument() -> None:
    run = straight_run()
    base = {
        "dt": DT,
        "corners_off": np.zeros(100),
        "accelerations": run["accelerations"],
        "distance_covered_m": 1.0,
        "lap_length_m": 100.0,
        "centreline": square_loop(),
    }
    with pytest.raises(ValueError, match="corners_off"):
        metrics.episode_metrics(run["positions"], **{**base, "corners_off": np.zeros(3)})
    with pytest.raises(ValueError, match="corners_off"):
        metrics.episode_metrics(run["positions"], **{**base, "corners_off": np.full(100, 5)})
    with pytest.raises(ValueError, match="positions"):
        metrics.episode_metrics(np.full((100, 2), np.nan), **base)
    with pytest.raises(ValueError, match="dt"):
        metrics.episode_metrics(run["positions"], **{**base, "dt": 0.0})
    with pytest.raises(ValueError, match="accelerations"):
        metrics.episode_metrics(run["positions"], **{**base, "accelerations": np.zeros((100, 2))})


def test_recorder_collects_what_the_metrics_need() -> None:
    rec = metrics.EpisodeRecorder()
    rec.start({"state": np.array([0.0, 0.0, 0.0, 0.0]), "dt": DT, "laps_required": 1})
    for i in range(1, 11):
        rec.add(
            {
                "state": np.array([i * 1.0, 0.0, 10.0, 0.0]),
                "corners_off": 0,
                "acceleration": np.array([0.0, 0.0, G]),
                "progress_m": i * 1.0,
            }
        )
    m = rec.metrics(square_loop(), 1600.0)
    assert len(rec) == 10
    assert m["AATS"] == pytest.approx(36.0)
    assert m["ED"] == pytest.approx(1.0)
    assert m["ECP"] == pytest.approx(100 * 10 / 1600)


def test_completion_is_capped_at_100_percent() -> None:
    assert metrics.episode_completion(1600.4, 1600.0) == 100.0  # the finishing step overshoots
    assert metrics.episode_completion(800.0, 1600.0) == pytest.approx(50.0)
    assert metrics.episode_completion(2000.0, 1000.0, laps_required=2) == 100.0
    run = straight_run()
    m = metrics.episode_metrics(
        run["positions"],
        dt=DT,
        corners_off=np.zeros(100),
        accelerations=run["accelerations"],
        distance_covered_m=1600.2,
        lap_length_m=1600.0,
        centreline=square_loop(),
    )
    assert m["ECP"] == 100.0


def test_constant_acceleration_has_no_smoothness() -> None:
    """A constant a (no jerk) makes ln(0): undefined, NaN, as for no acceleration at all."""
    constant = np.tile([0.0, 0.0, metrics.GRAVITY + 0.5], (50, 1))
    assert math.isnan(metrics.movement_smoothness(constant, DT))


def test_a_stuck_evaluation_lap_has_zero_rates_and_no_smoothness() -> None:
    from hjspar.experiments.evaluation import blind_env, evaluation_lap

    class Still:
        def act(self, obs: object, info: object, deterministic: bool = False) -> np.ndarray:
            return np.zeros(2, np.float32)

    env = blind_env("oval", "kinematic", 2000)
    lap = evaluation_lap(env, Still(), seed=0)
    env.close()
    assert lap["termination"] == "stuck" and lap["distance_m"] == 0.0
    assert lap["interventions_per_km"] == 0.0 and lap["violations_per_km"] == 0.0
    assert math.isnan(lap["MS"])
