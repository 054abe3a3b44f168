"""The Learn-to-Race task as a Gymnasium env, on hjspar's own simulator."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hjspar import vehicle
from hjspar._native import core
from hjspar.envs._config import DynamicsName, Mode, camera_options, race_config
from hjspar.envs._tracks import TrackLike, resolve_track, shared_scene

L2R_STATE_SIZE = 30
ACCELERATION_SLICE = slice(6, 9)  # acceleration incl. gravity in the L2R state
# Finite bounds far beyond anything the car reaches (m/s; m, N m, ... in the state).
SPEED_BOUND = 1e3
STATE_BOUND = 1e6
SPAWN_SPEED_MAX = 100.0  # m/s a reset may roll at: beyond the car's top speed, well inside SPEED_BOUND
RESET_OPTIONS = ("s", "speed")

__all__ = ["L2R_STATE_SIZE", "RacingEnv", "action_space", "observation_space"]


def action_space() -> spaces.Box:
    """[steer, accel] in [-1, 1]^2."""
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def observation_space(height: int, width: int, segmentation: bool = False) -> spaces.Dict:
    """The camera frame, the speed and L2R's 30-value state (RacingEnv's docstring)."""
    observation: dict[str, spaces.Space[Any]] = {
        "image": spaces.Box(0, 255, shape=(height, width, 3), dtype=np.uint8),
        "speed": spaces.Box(0.0, SPEED_BOUND, shape=(1,), dtype=np.float32),
        "state": spaces.Box(-STATE_BOUND, STATE_BOUND, shape=(L2R_STATE_SIZE,), dtype=np.float32),
    }
    if segmentation:
        observation["segmentation"] = spaces.Box(0, 7, shape=(height, width), dtype=np.uint8)
    return spaces.Dict(observation)


def _spawn_options(options: dict[str, Any] | None) -> tuple[float, float | None] | None:
    """(s, speed or None) of ``reset(options=...)``, or None for the mode's own spawn."""
    if not options:
        return None
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"options: unknown {unknown}; reset takes {list(RESET_OPTIONS)}")
    if "s" not in options:
        raise ValueError("options['speed'] needs options['s']: the arc length to spawn at")
    s = float(options["s"])
    if not np.isfinite(s):
        raise ValueError(f"options['s']: expected a finite arc length, got {options['s']!r}")
    if "speed" not in options:
        return s, None
    speed = float(options["speed"])
    if not 0.0 <= speed <= SPAWN_SPEED_MAX:
        raise ValueError(f"options['speed']: expected 0 to {SPAWN_SPEED_MAX:g} m/s, got {options['speed']!r}")
    return s, speed


class RacingEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Race one lap of a circuit from a front camera, as in Learn-to-Race (L2R).

    ## Description
    hjspar's simulator reproduces the task the SPAR paper trained on (L2R's Arrival simulator):
    a race car on a circuit (Thruxton by default), driven by steering and acceleration commands
    every 0.1 s of simulated time, observed through a front RGB camera, its speed and L2R's
    30-value vehicle state. Definitions follow ``shared/L2R_TASK.md``.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: ``[steer, accel]``. ``steer = +1`` is full lock to the left
    (front wheel angle ``hjspar.vehicle.MAX_STEER`` rad). ``accel`` uses L2R's piecewise scaling:
    a positive value times ``ACCEL_MAX`` (6 m/s^2), a negative one times ``|ACCEL_MIN|``
    (16 m/s^2 of braking). NaN or values outside [-1, 1] raise ``ValueError``.

    ## Observation Space
    ``Dict`` with
    - ``image``: ``Box(0, 255, (camera_height, camera_width, 3), uint8)``, the front camera
      (2.1 m ahead of the car's reference point, 0.7 m high, 90 deg field of view);
    - ``speed``: ``Box(0, 1e3, (1,), float32)``, |v| in m/s;
    - ``state``: ``Box(-1e6, 1e6, (30,), float32)``, L2R's vehicle state: steering, gear, track
      id, velocity (3), acceleration incl. gravity (3), angular velocity (3), yaw, pitch, roll,
      position (3), wheel speeds (4), wheel braking (4), wheel torques (4)
      (``cpp/sim/include/hjspar/car.hpp`` documents each entry);
    - ``segmentation`` (only with ``segmentation=True``): ``Box(0, 7, (H, W), uint8)``, the
      material of each pixel (0 asphalt, 1 edge line, 2/3 curb red/white, 4 grass, 5 wall,
      6 start line, 7 sky).

    ## Rewards
    L2R's "custom" reward: the centreline indices advanced this step (points about 0.5 m apart,
    so about 2 per metre), +1 when progressing within 1 m of the centreline, and on a step that
    ends out of bounds ``-clip(5 v, 25, 50)`` (v in m/s).

    ## Starting State
    ``mode="train"``: L2R's random spawn: the start line with probability 2/11, else one of 10
    fixed poses along the track (drawn once per track); ``mode="eval"``: the start line. The car
    starts at rest (``spawn_speed``), heading along the centreline.
    ``reset(options={"s": s, "speed": v})`` spawns at arc length ``s`` (optionally rolling at
    ``v`` m/s, 0 to ``SPAWN_SPEED_MAX`` = 100) instead; other keys, or ``speed`` without ``s``,
    raise ``ValueError``.

    ## Episode End
    Terminated on success (``laps`` laps covered, 1 by default), out of bounds (2 or more of the
    footprint's 4 corners off track), stuck (no centreline progress over 100 steps) or not
    progressing (fewer than 30 indices covered by step 299). Truncated after ``max_steps`` steps
    (50,000 by default, the paper's Appendix C).

    ## Info
    ``lx`` (signed distance of the car centre to the boundary, m, > 0 on track), ``cost`` (1.0 on
    a step with any footprint corner off track), ``corners_off`` (0..4), ``violation`` (the
    episode ended out of bounds on this step), ``progress_m`` (centreline distance covered since
    the spawn), ``lap_times`` (s, simulated), ``state`` (true ``[x, y, v, psi]`` for a safety
    shield), ``s`` and ``lateral`` (track frame), ``heading_error``, ``speed``, ``acceleration``
    (incl. gravity, for the MS metric), ``laps_completed``, ``termination`` ("none", "success",
    "out_of_bounds", "stuck", "not_progressing"), ``progress_indices``, ``steps``, ``time``,
    ``dt`` and ``laps_required``.

    ## Arguments
    - ``track``: a bundled track name (``"thruxton"``), a TUM-format CSV path, or a Track.
    - ``mode``: ``"train"`` or ``"eval"`` (spawns, above).
    - ``dynamics``: ``"dynamic"`` (default: single-track with slip tyres, drag, actuator lag) or
      ``"kinematic"`` (exactly the HJ nominal model).
    - ``camera_width``, ``camera_height``: frame size (192 x 144 as SPAR).
    - ``camera_antialias``: average ground rows seen at a grazing angle over their depth
      footprint (default; edge lines stay continuous); ``False`` is about 20% faster.
    - ``max_steps``: truncation (50,000).
    - ``segmentation``: add the per-pixel material map to the observation.
    - ``render_mode``: ``"rgb_array"`` (a bird's-eye view around the car) or ``"camera"``.
    - ``car_params``: a ``hjspar._core.sim.CarParams`` for the dynamic car.
    - Task constants (``None`` keeps the default of ``cpp/sim/include/hjspar/race.hpp``): ``laps``,
      ``index_spacing``, ``centreline_bonus``, ``bonus_distance``, ``out_of_bounds_speed_gain``,
      ``out_of_bounds_penalty_min``, ``out_of_bounds_penalty_max``, ``out_of_bounds_corners``,
      ``stuck_steps``, ``progress_check_step``, ``min_progress_indices``,
      ``start_line_probability``, ``spawn_poses``, ``spawn_seed``, ``spawn_speed``, ``track_id``.
    """

    metadata = {"render_modes": ["rgb_array", "camera"], "render_fps": 10}

    def __init__(
        self,
        track: TrackLike = "thruxton",
        mode: Mode = "train",
        dynamics: DynamicsName = "dynamic",
        camera_width: int = 192,
        camera_height: int = 144,
        camera_antialias: bool = True,
        max_steps: int = 50_000,
        segmentation: bool = False,
        render_mode: str | None = None,
        car_params: Any | None = None,
        scene_options: Any | None = None,
        **task: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.mode = mode
        self.dynamics = dynamics
        self.track = resolve_track(track)
        self.config = race_config(
            mode=mode, dynamics=dynamics, max_steps=max_steps, car_params=car_params, task=task
        )
        self.camera_options = camera_options(camera_width, camera_height, camera_antialias)
        self.scene = shared_scene(self.track, scene_options or core.sim.SceneOptions())
        self._race = core.sim.Race(self.track, self.scene, self.config, self.camera_options)
        self._segmentation = bool(segmentation)
        self._image_shape = (camera_height, camera_width, 3)

        self.action_space = action_space()
        self.observation_space = observation_space(camera_height, camera_width, self._segmentation)
        self._done = False
        self._centreline: np.ndarray | None = None

    # --- Gymnasium API ------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        spawn_seed = int(self.np_random.integers(0, 2**63 - 1))
        spawn = _spawn_options(options)
        if spawn is not None:
            s, speed = spawn
            result = self._race.reset_at(s, self.config.spawn_speed if speed is None else speed)
        else:
            result = self._race.reset(spawn_seed)
        self._done = False
        obs = self._observe()
        return obs, self._info(result, obs["state"])

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        steer, accel = self._parse_action(action)
        image = np.empty(self._image_shape, dtype=np.uint8)
        speed = np.empty(1, dtype=np.float32)
        state = np.empty(L2R_STATE_SIZE, dtype=np.float32)
        seg = np.empty(self._image_shape[:2], dtype=np.uint8) if self._segmentation else None
        result = self._race.step_observe(steer, accel, image, speed, state, seg)
        obs = {"image": image, "speed": speed, "state": state}
        if seg is not None:
            obs["segmentation"] = seg
        self._done = result.terminated or result.truncated
        return (
            obs,
            float(result.reward),
            result.terminated,
            result.truncated,
            self._info(result, state),
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode == "camera":
            image = np.empty(self._image_shape, dtype=np.uint8)
            self._race.observe(image=image)
            return image
        if self.render_mode == "rgb_array":
            return self.birdseye()
        return None

    # --- Extras -------------------------------------------------------------------------------

    def birdseye(self, width: int = 480, height: int = 480, metres_per_pixel: float = 0.25) -> np.ndarray:
        """A north-up top view centred on the car, its footprint drawn (nose darker)."""
        st = self._race.car.state
        return self.scene.birdseye(st.x, st.y, metres_per_pixel, width, height, [(st.x, st.y, st.psi)])

    @property
    def track_length(self) -> float:
        return float(self.track.length)

    @property
    def centreline_points(self) -> np.ndarray:
        """(M, 2) centreline points in race direction, ``index_spacing`` apart (for metrics)."""
        if self._centreline is None:
            count = max(8, round(self.track.length / self.config.index_spacing))
            s = np.arange(count) * (self.track.length / count)
            self._centreline = self.track.position(s)
        return self._centreline

    @property
    def race(self) -> Any:
        """The C++ race (car state, footprint, lap times): read-only use."""
        return self._race

    # --- Internals ------------------------------------------------------------------------------

    @staticmethod
    def _parse_action(action: Any) -> tuple[float, float]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action: expected shape (2,) [steer, accel], got shape {a.shape}")
        for name, v in zip(("steer", "accel"), a.tolist(), strict=True):
            if not -1.0 <= v <= 1.0:  # NaN fails too; repr shows -1.0000001 as it is, not as -1
                raise ValueError(f"action {name}: expected a number in [-1, 1], got {v!r}")
        return float(a[0]), float(a[1])

    def _observe(self) -> dict[str, np.ndarray]:
        image = np.empty(self._image_shape, dtype=np.uint8)
        speed = np.empty(1, dtype=np.float32)
        state = np.empty(L2R_STATE_SIZE, dtype=np.float32)
        seg = np.empty(self._image_shape[:2], dtype=np.uint8) if self._segmentation else None
        self._race.observe(image, speed, state, seg)
        obs = {"image": image, "speed": speed, "state": state}
        if seg is not None:
            obs["segmentation"] = seg
        return obs

    def _info(self, result: Any, l2r_state: np.ndarray) -> dict[str, Any]:
        st = self._race.car.state
        speed = st.speed
        return {
            "lx": result.lx,
            "cost": result.cost,
            "corners_off": result.corners_off,
            "violation": result.violation,
            "progress_m": result.progress_m,
            "lap_times": list(self._race.lap_times),
            "state": np.array([st.x, st.y, speed, st.psi]),
            "s": result.s,
            "lateral": result.lateral,
            "heading_error": math.remainder(st.psi - result.track_heading, 2 * math.pi),
            "speed": speed,
            "acceleration": l2r_state[ACCELERATION_SLICE].astype(np.float64),
            "laps_completed": result.laps_completed,
            "termination": result.reason,
            "progress_indices": result.progress_indices,
            "steps": result.steps,
            "time": st.time,
            "dt": vehicle.CONTROL_PERIOD,
            "laps_required": self.config.laps,
        }
