"""What every hjspar agent offers: an action for an observation, optionally deterministic."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Agent", "EXPLORATION_LOW", "EXPLORATION_HIGH"]

# L2R's random exploration range for [steer, accel] (SPAR's release): no hard braking, because a
# uniform accel in [-1, 1] would brake 16 m/s^2 as often as it drives 6 m/s^2 and never move.
EXPLORATION_LOW = np.array([-1.0, -0.125], dtype=np.float32)
EXPLORATION_HIGH = np.array([1.0, 1.0], dtype=np.float32)


@runtime_checkable
class Agent(Protocol):
    def act(self, observation: Any, info: Mapping[str, Any], deterministic: bool = False) -> np.ndarray:
        """The normalised action [steer, accel] in [-1, 1]^2 for this observation."""
        ...
