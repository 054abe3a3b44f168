"""The paper's baselines without learning: Random, and SafeRandom (Random inside the HJ shield)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from hjspar.agents.base import EXPLORATION_HIGH, EXPLORATION_LOW
from hjspar.wrappers.shield import SafetyShield, ValueLike

__all__ = ["RandomAgent", "safe_random"]


class RandomAgent:
    """Uniform actions in L2R's exploration range, [-1, 1] x [-0.125, 1], from its own generator.

    ``deterministic`` is accepted for the agent protocol and ignored: a random agent has no mode.
    """

    def __init__(
        self,
        seed: int | None = None,
        low: np.ndarray = EXPLORATION_LOW,
        high: np.ndarray = EXPLORATION_HIGH,
    ) -> None:
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)
        if self.low.shape != (2,) or self.high.shape != (2,):
            raise ValueError("low, high: expected [steer, accel] bounds of shape (2,)")
        if np.any(self.low < -1) or np.any(self.high > 1) or np.any(self.low > self.high):
            raise ValueError(f"low, high: expected -1 <= low <= high <= 1, got {self.low}, {self.high}")
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: Any, info: Mapping[str, Any], deterministic: bool = False) -> np.ndarray:
        return self.rng.uniform(self.low, self.high).astype(np.float32)


def safe_random(
    env: gym.Env, value: ValueLike, margin: float = 4.2, seed: int | None = None
) -> tuple[SafetyShield, RandomAgent]:
    """SafeRandom: the env inside the HJ shield with margin ``margin`` m, and the Random agent
    that drives it (act on the returned env)."""
    return SafetyShield(env, value, margin), RandomAgent(seed)
