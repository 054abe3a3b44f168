"""Gymnasium envs of the racing task, registered under the ``hjspar/`` namespace at import time.

- ``hjspar/Thruxton-v0``: the SPAR paper's circuit.
- ``hjspar/Racing-v0``: any track, ``gymnasium.make("hjspar/Racing-v0", track=PATH_OR_NAME)``.

Both also build as vector envs stepped in C++: ``gymnasium.make_vec(id, num_envs=N)``.
``save_gif`` writes an episode's ``render()`` frames as a video.
"""

from __future__ import annotations

import gymnasium

from hjspar.envs.racing_env import L2R_STATE_SIZE, RacingEnv
from hjspar.envs.vector_env import RacingVectorEnv
from hjspar.envs.video import save_gif

__all__ = ["L2R_STATE_SIZE", "RacingEnv", "RacingVectorEnv", "register_envs", "save_gif"]

_IDS = {"hjspar/Thruxton-v0": {"track": "thruxton"}, "hjspar/Racing-v0": {}}


def register_envs() -> None:
    """Registers hjspar's env ids with Gymnasium (idempotent)."""
    for env_id, kwargs in _IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="hjspar.envs.racing_env:RacingEnv",
            vector_entry_point="hjspar.envs.vector_env:RacingVectorEnv",
            kwargs=dict(kwargs),
        )


register_envs()
