"""Safety-Gymnasium's step API: ``(obs, reward, cost, terminated, truncated, info)``.

Safety-Gymnasium and OmniSafe expect a cost next to the reward. The racing env reports it in
``info["cost"]`` (1.0 on a step with any footprint corner off the track); this adapter moves it
into the tuple. Wrap it last: Gymnasium wrappers above it would expect five values.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

__all__ = ["SafetyGymnasiumAdapter"]


class SafetyGymnasiumAdapter(gym.Wrapper[Any, np.ndarray, Any, np.ndarray], gym.utils.RecordConstructorArgs):
    """Returns the 6-tuple ``(obs, reward, cost, terminated, truncated, info)`` from ``step``.

    Args:
        env: any env whose ``info`` carries a numeric ``cost_key`` entry (the racing envs do,
            also inside :class:`~hjspar.wrappers.SafetyShield`).
        cost_key: the ``info`` entry used as the cost.
    """

    def __init__(self, env: gym.Env, cost_key: str = "cost") -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cost_key=cost_key)
        super().__init__(env)
        self.cost_key = cost_key

    def step(  # type: ignore[override]  # Safety-Gymnasium's 6-tuple by design
        self, action: np.ndarray
    ) -> tuple[Any, SupportsFloat, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.cost_key not in info:
            raise KeyError(f"info has no {self.cost_key!r} entry to report as the cost")
        return obs, reward, float(info[self.cost_key]), terminated, truncated, info
