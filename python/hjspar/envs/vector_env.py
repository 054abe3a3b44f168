"""Several racing cars stepped together in C++ (OpenMP, GIL released): a Gymnasium VectorEnv."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hjspar._native import core
from hjspar.envs._config import DynamicsName, Mode, camera_options, race_config
from hjspar.envs._tracks import TrackLike, resolve_track, shared_scene
from hjspar.envs.racing_env import L2R_STATE_SIZE, action_space, observation_space

__all__ = ["RacingVectorEnv"]


class RacingVectorEnv(VectorEnv):
    """``num_envs`` independent copies of :class:`RacingEnv` on one track, stepped in C++.

    Same arguments, spaces, rewards and rules as ``RacingEnv`` (its docstring), batched along a
    leading axis. Finished sub-envs reset on their next step (Gymnasium's ``NEXT_STEP``
    autoreset): that step ignores their action and returns the first observation of the new
    episode with reward 0. ``num_threads`` caps the OpenMP threads the cars are spread over
    (default: OpenMP's, i.e. ``OMP_NUM_THREADS`` or every core). ``infos`` holds one array per
    key (``lx``, ``cost``, ``corners_off``, ``violation``, ``progress_m``, ``s``, ``lateral``,
    ``laps_completed``, ``steps``, ``state`` (num_envs, 4) = [x, y, v, psi], ``termination``
    (strings) and ``autoreset``).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 4,
        track: TrackLike = "thruxton",
        mode: Mode = "train",
        dynamics: DynamicsName = "dynamic",
        camera_width: int = 192,
        camera_height: int = 144,
        camera_antialias: bool = True,
        max_steps: int = 50_000,
        num_threads: int | None = None,
        car_params: Any | None = None,
        scene_options: Any | None = None,
        **task: Any,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        self.num_envs = num_envs
        self.track = resolve_track(track)
        self.config = race_config(
            mode=mode, dynamics=dynamics, max_steps=max_steps, car_params=car_params, task=task
        )
        self.camera_options = camera_options(camera_width, camera_height, camera_antialias)
        self.scene = shared_scene(self.track, scene_options or core.sim.SceneOptions())
        self._races = core.sim.VectorRace(self.track, self.scene, self.config, self.camera_options, num_envs)
        if num_threads is not None:
            if not isinstance(num_threads, int) or num_threads < 1:
                raise ValueError(f"num_threads: expected an integer >= 1, got {num_threads!r}")
            self._races.threads = num_threads
        self.single_action_space = action_space()
        self.single_observation_space = observation_space(camera_height, camera_width)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._image_shape = (num_envs, camera_height, camera_width, 3)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed if isinstance(seed, int) or seed is None else None)
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seed)}")
            rngs = [np.random.default_rng(int(s)) for s in seed]
            seeds = np.array([r.integers(0, 2**63 - 1) for r in rngs], dtype=np.uint64)
        else:
            seeds = self.np_random.integers(0, 2**63 - 1, size=self.num_envs).astype(np.uint64)
        batch = self._races.reset(seeds)
        return self._observe(), self._infos(batch)

    def step(
        self, actions: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions: expected shape ({self.num_envs}, 2), got {a.shape}")
        batch = self._races.step(a)
        rewards, terminated, truncated = (
            batch.pop("reward"),
            batch.pop("terminated"),
            batch.pop("truncated"),
        )
        return self._observe(), rewards, terminated, truncated, self._infos(batch)

    def _observe(self) -> dict[str, np.ndarray]:
        images = np.empty(self._image_shape, dtype=np.uint8)
        speeds = np.empty((self.num_envs, 1), dtype=np.float32)
        states = np.empty((self.num_envs, L2R_STATE_SIZE), dtype=np.float32)
        self._races.observe(images, speeds, states)
        return {"image": images, "speed": speeds, "state": states}

    @staticmethod
    def _infos(batch: dict[str, Any]) -> dict[str, Any]:
        for key in ("reward", "terminated", "truncated"):
            batch.pop(key, None)
        batch["termination"] = np.array(batch["termination"])
        return batch
