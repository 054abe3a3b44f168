"""The Gymnasium env: API conformance, L2R's rules, determinism, bad input, robustness."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hjspar
from hjspar import vehicle
from hjspar.agents import PurePursuitDriver
from hjspar.envs import RacingEnv, RacingVectorEnv
from hjspar.metrics import EpisodeRecorder
from sim_tracks import HALF_WIDTH, RADIUS, STRAIGHT, write_oval_csv

INFO_KEYS = {"lx", "cost", "corners_off", "violation", "progress_m", "lap_times", "state"}


@pytest.fixture(scope="module")
def oval_csv(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(write_oval_csv(tmp_path_factory.mktemp("tracks") / "oval.csv"))


def make(oval_csv: str, **kwargs: object) -> gymnasium.Env:
    return gymnasium.make("hjspar/Racing-v0", track=oval_csv, **kwargs)


def run(env: gymnasium.Env, action: np.ndarray, steps: int) -> tuple[list[float], dict, bool, bool]:
    rewards: list[float] = []
    info: dict = {}
    terminated = truncated = False
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        if terminated or truncated:
            break
    return rewards, info, terminated, truncated


def test_ids_are_registered_at_import() -> None:
    assert hjspar.envs is not None
    for env_id in ("hjspar/Thruxton-v0", "hjspar/Racing-v0"):
        assert env_id in gymnasium.registry


def test_passes_gymnasiums_env_checker(oval_csv: str) -> None:
    env = make(oval_csv, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    frame = env.unwrapped.render()
    assert frame.ndim == 3 and frame.shape[2] == 3


def test_spaces_and_info(oval_csv: str) -> None:
    env = make(oval_csv, camera_width=96, camera_height=72, segmentation=True)
    obs, info = env.reset(seed=1)
    assert obs["image"].shape == (72, 96, 3) and obs["image"].dtype == np.uint8
    assert obs["speed"].shape == (1,) and obs["speed"].dtype == np.float32
    assert obs["state"].shape == (30,) and obs["state"].dtype == np.float32
    assert obs["segmentation"].shape == (72, 96)
    assert env.observation_space.contains(obs)
    obs, _, _, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert set(info) >= INFO_KEYS
    x, y, v, psi = info["state"]
    assert v == pytest.approx(float(obs["speed"][0]), rel=1e-6)
    assert (x, y) == pytest.approx((float(obs["state"][15]), float(obs["state"][16])), rel=1e-6)
    assert info["lx"] > 0 and info["cost"] == 0.0 and info["corners_off"] == 0
    assert not info["violation"]


def test_step_determinism_for_a_seed(oval_csv: str) -> None:
    trajectories = []
    for _ in range(2):
        env = make(oval_csv)
        env.action_space.seed(5)
        obs, _ = env.reset(seed=42)
        frames = [obs["image"]]
        for _ in range(30):
            obs, *_ = env.step(env.action_space.sample())
            frames.append(obs["image"])
        trajectories.append((np.stack(frames), obs["state"]))
    np.testing.assert_array_equal(trajectories[0][0], trajectories[1][0])
    np.testing.assert_array_equal(trajectories[0][1], trajectories[1][1])


@pytest.mark.parametrize(
    ("action", "match"),
    [
        ([math.nan, 0.0], "steer"),
        ([0.0, 1.5], "accel"),
        ([-2.0, 0.0], "steer"),
        ([0.0, 0.0, 0.0], "shape"),
        ([-1.0000001, 0.0], r"steer: expected a number in \[-1, 1\], got -1.0000001"),
        ([0.0, 1 + 1e-12], r"accel: .* got 1.000000000001"),
    ],
)
def test_bad_actions_raise_clear_errors(oval_csv: str, action: list[float], match: str) -> None:
    env = make(oval_csv)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(np.array(action))
    env.step(np.zeros(2))  # the env is still usable


def test_bad_arguments_name_themselves(oval_csv: str) -> None:
    with pytest.raises(ValueError, match="mode"):
        make(oval_csv, mode="race")
    with pytest.raises(ValueError, match="dynamics"):
        make(oval_csv, dynamics="magic")
    with pytest.raises(ValueError, match="stuck_steps"):
        make(oval_csv, stuck_steps=0)
    with pytest.raises(ValueError, match="camera"):
        make(oval_csv, camera_width=2)
    with pytest.raises(ValueError, match="no such track"):
        make("/nonexistent/track.csv")


def test_eval_starts_on_the_line_and_train_spawns_follow_l2r(oval_csv: str) -> None:
    env = make(oval_csv, mode="eval")
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert info["s"] == pytest.approx(0.0, abs=1e-6) and info["state"][2] == 0.0
    train = make(oval_csv, mode="train")
    spawns = {round(train.reset(seed=seed)[1]["s"], 3) for seed in range(60)}
    poses = {round(s, 3) for s in train.unwrapped.race.spawn_arc_lengths}
    assert len(poses) == 10
    assert spawns <= poses | {0.0}
    assert 0.0 in spawns and len(spawns) >= 8


def test_reward_counts_indices_plus_the_centreline_bonus(oval_csv: str) -> None:
    env = make(oval_csv, mode="eval")
    env.reset(seed=0)
    rewards, info, *_ = run(env, np.array([0.0, 0.5]), 40)
    assert info["progress_m"] > 20
    # On the centreline: each progressing step pays its indices + 1.
    _, r, _, _, info = env.step(np.array([0.0, 0.5]))
    assert info["progress_indices"] > 0
    assert r == info["progress_indices"] + 1.0
    assert sum(rewards) > 2 * 20  # about 2 indices per metre


def test_leaving_the_track_terminates_with_the_speed_penalty(oval_csv: str) -> None:
    env = make(oval_csv, mode="eval")
    env.reset(seed=0)
    rewards, info, terminated, truncated = run(env, np.array([1.0, 1.0]), 200)  # full lock left
    assert terminated and not truncated
    assert info["termination"] == "out_of_bounds" and info["violation"]
    assert info["corners_off"] >= 2 and info["cost"] == 1.0
    speed = info["state"][2]
    penalty = float(np.clip(5 * speed, 25, 50))
    assert rewards[-1] <= -penalty + info["progress_indices"] + 1.0 + 1e-9
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_stuck_and_not_progressing(oval_csv: str) -> None:
    env = make(oval_csv, mode="eval")
    env.reset(seed=0)
    _, info, terminated, _ = run(env, np.array([0.0, 0.0]), 500)  # never moves
    assert terminated and info["termination"] == "stuck" and info["steps"] == 100
    slow = make(oval_csv, mode="eval", progress_check_step=20, min_progress_indices=1000)
    slow.reset(seed=0)
    _, info, terminated, _ = run(slow, np.array([0.0, 1.0]), 500)
    assert terminated and info["termination"] == "not_progressing" and info["steps"] == 21


def test_truncation_at_max_steps(oval_csv: str) -> None:
    env = make(oval_csv, mode="eval", max_steps=7)
    env.reset(seed=0)
    _, info, terminated, truncated = run(env, np.array([0.0, 0.3]), 50)
    assert truncated and not terminated and info["steps"] == 7


@pytest.mark.parametrize("dynamics", ["dynamic", "kinematic"])
def test_the_classical_driver_laps_the_oval(oval_csv: str, dynamics: str) -> None:
    env = make(oval_csv, mode="eval", dynamics=dynamics)
    driver = PurePursuitDriver(env.unwrapped.track)
    _, info = env.reset(seed=0)
    recorder = EpisodeRecorder()
    recorder.start(info)
    for _ in range(2000):
        _, _, terminated, truncated, info = env.step(driver.act(None, info))
        recorder.add(info)
        if terminated or truncated:
            break
    assert info["termination"] == "success" and len(info["lap_times"]) == 1
    lap = 2 * STRAIGHT + 2 * math.pi * RADIUS
    assert info["progress_m"] >= lap
    m = recorder.metrics(env.unwrapped.centreline_points, env.unwrapped.track_length)
    assert m["ECP"] >= 100.0 and m["TrA"] == 1.0 and m["ADE"] < 1.0
    assert m["AATS"] == pytest.approx(lap / info["lap_times"][0] * 3.6, rel=0.05)
    assert m["AATS"] > 60.0


def test_the_classical_driver_beats_l2rs_mpc_on_thruxton() -> None:
    env = gymnasium.make("hjspar/Thruxton-v0", mode="eval", camera_width=16, camera_height=12)
    driver = PurePursuitDriver(env.unwrapped.track)
    _, info = env.reset(seed=0)
    worst_corners = 0
    for _ in range(5000):
        _, _, terminated, truncated, info = env.step(driver.act(None, info))
        worst_corners = max(worst_corners, info["corners_off"])
        if terminated or truncated:
            break
    assert info["termination"] == "success" and worst_corners == 0
    average_kmh = env.unwrapped.track_length / info["lap_times"][0] * 3.6
    assert average_kmh > 45.1  # L2R's MPC (the paper's Table 4)


def test_kinematic_mode_moves_like_the_nominal_model(oval_csv: str) -> None:
    env = make(oval_csv, mode="eval", dynamics="kinematic")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 1.0]))
    assert info["state"][2] == pytest.approx(vehicle.ACCEL_MAX * vehicle.CONTROL_PERIOD)


def test_random_actions_never_break_the_env(oval_csv: str) -> None:
    env = make(oval_csv, camera_width=32, camera_height=24)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    episodes = 0
    for _ in range(3000):
        # SPAR's exploration (accel in [-0.125, 1]): fast enough to crash now and then.
        obs, reward, terminated, truncated, info = env.step(rng.uniform([-1.0, -0.125], [1.0, 1.0]))
        assert np.isfinite(reward) and np.all(np.isfinite(obs["state"]))
        assert 0 <= info["corners_off"] <= 4
        if terminated or truncated:
            episodes += 1
            env.reset()
    assert episodes > 3


def test_vector_env_steps_cars_independently_with_next_step_autoreset(oval_csv: str) -> None:
    envs = gymnasium.make_vec("hjspar/Racing-v0", num_envs=3, track=oval_csv, mode="eval", max_steps=5)
    assert isinstance(envs, RacingVectorEnv)
    obs, infos = envs.reset(seed=0)
    assert obs["image"].shape == (3, 144, 192, 3)
    actions = np.array([[0.0, 1.0], [0.0, 0.5], [0.0, 0.0]])
    for _ in range(5):
        obs, rewards, terminated, truncated, infos = envs.step(actions)
    assert np.all(truncated) and not np.any(terminated)
    assert infos["state"][0, 2] > infos["state"][1, 2] > infos["state"][2, 2] == 0.0
    obs, rewards, terminated, truncated, infos = envs.step(actions)  # the autoreset step
    assert np.all(infos["autoreset"]) and np.all(rewards == 0.0)
    assert np.all(obs["speed"] == 0.0)
    # The same cars stepped one by one agree with the batch.
    single = RacingEnv(track=oval_csv, mode="eval", max_steps=5)
    single.reset(seed=0)
    for _ in range(5):
        single_obs, *_ = single.step(actions[0])
    vec = RacingVectorEnv(num_envs=1, track=oval_csv, mode="eval", max_steps=5)
    vec.reset(seed=0)
    for _ in range(5):
        vec_obs, *_ = vec.step(actions[:1])
    np.testing.assert_array_equal(single_obs["image"], vec_obs["image"][0])
    with pytest.raises(ValueError, match="env 1"):
        vec2 = RacingVectorEnv(num_envs=2, track=oval_csv)
        vec2.reset(seed=0)
        vec2.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))


def test_off_track_car_reports_negative_lx(oval_csv: str) -> None:
    env = RacingEnv(track=oval_csv, mode="eval")
    env.reset(seed=0, options={"s": 50.0})
    assert env.race.footprint[0][1] == pytest.approx(-RADIUS + vehicle.FOOTPRINT_WIDTH / 2, abs=1e-6)
    _, info = env.reset(seed=0, options={"s": 50.0})
    assert info["lx"] == pytest.approx(HALF_WIDTH, abs=1e-3)


def test_bundled_track_names_resolve(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="bundled"):
        RacingEnv(track="no-such-circuit")


def test_render_modes_and_segmentation(oval_csv: str) -> None:
    env = RacingEnv(track=oval_csv, mode="eval", render_mode="camera", segmentation=True)
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), obs["image"])
    assert set(np.unique(obs["segmentation"])) <= set(range(8))
    assert info["heading_error"] == pytest.approx(0.0, abs=1e-3)
    obs, *_ = env.step(np.array([0.2, 1.0]))
    car = env.race.car.state
    rgb, seg = env.race.camera.render(env.scene, car.x, car.y, car.psi, segmentation=True)
    np.testing.assert_array_equal(obs["image"], rgb)
    np.testing.assert_array_equal(obs["segmentation"], seg)
    top = RacingEnv(track=oval_csv, mode="eval", render_mode="rgb_array")
    top.reset(seed=0)
    assert top.render().shape == (480, 480, 3)
    with pytest.raises(ValueError, match="render_mode"):
        RacingEnv(track=oval_csv, render_mode="human")


def test_episode_video_is_written_as_a_gif(oval_csv: str, tmp_path: Path) -> None:
    from PIL import Image

    from hjspar.envs.video import save_gif

    env = RacingEnv(track=oval_csv, mode="eval", render_mode="camera", camera_width=64, camera_height=48)
    env.reset(seed=0, options={"s": 10.0, "speed": 20.0})
    frames = [env.render()]
    for _ in range(4):
        env.step(np.array([0.0, 1.0]))
        frames.append(env.render())
    path = tmp_path / "episode.gif"
    save_gif(frames, path, fps=10)
    with Image.open(path) as gif:
        assert gif.n_frames == 5 and gif.size == (64, 48)
    with pytest.raises(ValueError, match="frames"):
        save_gif([frames[0], frames[1][:10]], tmp_path / "bad.gif")


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"speed": 30.0}, r"options\['speed'\] needs options\['s'\]"),
        ({"s": 10.0, "speed": 1e9}, r"options\['speed'\]: expected 0 to 100 m/s, got 1000000000.0"),
        ({"s": 10.0, "speed": -1.0}, "expected 0 to 100"),
        ({"s": 10.0, "speed": math.nan}, "expected 0 to 100"),
        ({"s": 10.0, "sped": 3.0}, r"unknown \['sped'\]"),
    ],
)
def test_reset_options_are_checked(oval_csv: str, options: dict, match: str) -> None:
    env = RacingEnv(track=oval_csv, mode="eval", camera_width=16, camera_height=12)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    obs, info = env.reset(seed=0, options={"s": 10.0, "speed": 100.0})
    assert env.observation_space.contains(obs) and info["speed"] == pytest.approx(100.0)
