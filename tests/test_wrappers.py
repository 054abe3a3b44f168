"""The HJ safety shield, its vector form, the Safety-Gymnasium adapter and the Random agents."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import hjspar
from hjspar.agents import EXPLORATION_HIGH, EXPLORATION_LOW, Agent, PurePursuitDriver, RandomAgent
from hjspar.track_value import TrackValue
from hjspar.wrappers import SafetyGymnasiumAdapter, SafetyShield, VectorSafetyShield

SMALL_CAMERA = {"camera_width": 16, "camera_height": 12, "camera_antialias": False}


def oval_env(**kwargs: object) -> gymnasium.Env:
    return gymnasium.make("hjspar/Racing-v0", track="oval", **(SMALL_CAMERA | kwargs))


def test_the_shield_intervenes_exactly_when_the_value_is_below_the_margin(oval_value: TrackValue) -> None:
    margin = 3.0
    env = SafetyShield(oval_env(), oval_value, margin=margin, creep_speed=0.0)
    agent = RandomAgent(3)
    obs, info = env.reset(seed=1)
    seen = {True: 0, False: 0}
    for _ in range(600):
        before = info
        action = agent.act(obs, info)
        obs, _, terminated, truncated, info = env.step(action)
        expected = before["hj_value"] < margin
        assert info["intervened"] == expected
        seen[expected] += 1
        np.testing.assert_array_equal(info["agent_action"], action)
        applied = before["safe_action"] if expected else action
        np.testing.assert_array_equal(info["applied_action"], applied)
        state = np.asarray(info["state"])[None, :]
        assert info["hj_value"] == pytest.approx(float(oval_value.interpolate(state)[0]))
        if terminated or truncated:
            obs, info = env.reset()
            assert info["intervened"] is False
    assert seen[True] > 0 and seen[False] > 0  # both branches were exercised


def test_without_creep_the_safe_action_is_the_optimal_control(oval_value: TrackValue) -> None:
    env = SafetyShield(oval_env(), oval_value, margin=3.0, creep_speed=0.0)
    _, info = env.reset(seed=0)
    expected = oval_value.optimal_control(np.asarray(info["state"])[None, :])[0]
    np.testing.assert_allclose(info["safe_action"], expected, rtol=1e-6)


def test_below_the_creep_speed_the_safe_action_does_not_brake(oval_value: TrackValue) -> None:
    env = SafetyShield(oval_env(), oval_value, margin=3.0, creep_speed=2.0, creep_accel=0.3)
    _, info = env.reset(seed=0)  # at rest on the start line
    assert info["speed"] < 2.0
    assert info["safe_action"][1] >= 0.3
    raw = oval_value.optimal_control(np.asarray(info["state"])[None, :])[0]
    assert info["safe_action"][0] == pytest.approx(raw[0])  # the steering is the value's


def test_a_nan_value_counts_as_unsafe(oval_value: TrackValue) -> None:
    nan_value = TrackValue(
        oval_value.track,
        oval_value.params,
        oval_value.segments,
        [np.full_like(v, np.nan) for v in oval_value.values],
    )
    env = SafetyShield(oval_env(), nan_value, margin=0.0)
    obs, info = env.reset(seed=0)
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
        assert info["intervened"]


@pytest.mark.parametrize("margin", [-1e6, 1e6])  # never / always intervening
def test_a_nan_action_is_refused_whether_or_not_the_shield_intervenes(
    oval_value: TrackValue, margin: float
) -> None:
    env = SafetyShield(oval_env(), oval_value, margin=margin)
    env.reset(seed=0)
    assert env.intervenes() == (margin > 0)
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(ValueError, match="finite numbers.*whatever the value"):
            env.step(np.array(bad, dtype=np.float32))
    env.step(np.zeros(2, dtype=np.float32))  # the episode goes on
    envs = gymnasium.make_vec("hjspar/Racing-v0", num_envs=2, track="oval", **SMALL_CAMERA)
    shielded = VectorSafetyShield(envs, oval_value, margin=margin)
    shielded.reset(seed=0)
    with pytest.raises(ValueError, match="finite numbers"):
        shielded.step(np.array([[0.0, 0.0], [np.nan, 0.0]], dtype=np.float32))
    shielded.close()


def test_the_shield_rejects_a_value_of_another_track(oval_value: TrackValue) -> None:
    with pytest.raises(ValueError, match="solved for track"):
        SafetyShield(gymnasium.make("hjspar/Racing-v0", track="twisty", **SMALL_CAMERA), oval_value)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"margin": float("nan")}, "margin"),
        ({"creep_speed": -1.0}, "creep_speed"),
        ({"creep_accel": 2.0}, "creep_accel"),
    ],
)
def test_the_shield_rejects_bad_settings(oval_value: TrackValue, kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SafetyShield(oval_env(), oval_value, **kwargs)


def test_the_shield_loads_a_value_file_and_keeps_the_spaces(oval_value_file: object) -> None:
    inner = oval_env()
    env = SafetyShield(inner, oval_value_file)  # type: ignore[arg-type]
    assert env.observation_space == inner.observation_space
    assert env.action_space == inner.action_space
    with pytest.raises(TypeError, match="TrackValue"):
        SafetyShield(oval_env(), 42)  # type: ignore[arg-type]


def test_the_vector_shield_applies_the_same_rule(oval_value: TrackValue) -> None:
    margin = 3.0
    envs = gymnasium.make_vec("hjspar/Racing-v0", num_envs=3, track="oval", max_steps=150, **SMALL_CAMERA)
    shielded = VectorSafetyShield(envs, oval_value, margin=margin, creep_speed=0.0)
    rng = np.random.default_rng(0)
    _, infos = shielded.reset(seed=4)
    resetting = np.zeros(3, dtype=bool)
    interventions = 0
    for _ in range(300):
        actions = rng.uniform(EXPLORATION_LOW, EXPLORATION_HIGH, size=(3, 2)).astype(np.float32)
        expected = (infos["hj_value"] < margin) & ~resetting
        previous_safe = infos["safe_action"]
        _, _, terminated, truncated, infos = shielded.step(actions)
        np.testing.assert_array_equal(infos["intervened"], expected)
        np.testing.assert_array_equal(infos["applied_action"][expected], previous_safe[expected])
        interventions += int(expected.sum())
        resetting = terminated | truncated
    assert interventions > 0


def test_the_adapter_returns_safety_gymnasiums_six_tuple(oval_value: TrackValue) -> None:
    env = SafetyGymnasiumAdapter(SafetyShield(oval_env(), oval_value, margin=0.0))
    env.reset(seed=0)
    costs = []
    for _ in range(200):
        result = env.step(np.array([1.0, 1.0], dtype=np.float32))  # full lock, full throttle
        assert len(result) == 6
        _, _, cost, terminated, truncated, info = result
        assert cost == info["cost"]
        costs.append(cost)
        if terminated or truncated:
            break
    assert set(costs) <= {0.0, 1.0}


def test_the_random_agent_samples_the_exploration_range() -> None:
    agent = RandomAgent(seed=5)
    actions = np.array([agent.act(None, {}) for _ in range(2000)])
    assert actions.dtype == np.float32
    assert np.all(actions >= EXPLORATION_LOW) and np.all(actions <= EXPLORATION_HIGH)
    assert actions[:, 1].min() < -0.1 and actions[:, 1].max() > 0.95
    again = RandomAgent(seed=5)
    np.testing.assert_array_equal(again.act(None, {}), actions[0])
    with pytest.raises(ValueError, match="low, high"):
        RandomAgent(low=np.array([-2.0, 0.0]))


def test_agents_follow_the_protocol(oval: hjspar.Track) -> None:
    assert isinstance(RandomAgent(), Agent)
    assert isinstance(PurePursuitDriver(oval._native), Agent)


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
def test_the_shielded_env_passes_gymnasiums_checker(oval_value: TrackValue) -> None:
    from gymnasium.utils.env_checker import check_env

    env = SafetyShield(oval_env(), oval_value, margin=3.0)
    check_env(env, skip_render_check=True)
    assert env.spec is not None and env.spec.additional_wrappers[-1].name == "SafetyShield"
