"""What hjspar's agents offer.

- ``Agent``: an action for an env observation (every agent: Random, the classical driver, SAC,
  SPAR), optionally deterministic.
- ``Learner``: what the training loop calls on a learning agent (SAC, SafeSAC's SAC, SPAR), on the
  observation vectors it already encoded: ``act_features``, ``decide``, ``update``, its state.
- ``AntiStall``: the one rule that keeps every agent's action from holding a stopped car still.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from hjspar.training.replay import Batch

__all__ = ["EXPLORATION_HIGH", "EXPLORATION_LOW", "Agent", "AntiStall", "Decision", "Learner"]

# L2R's random exploration range for [steer, accel] (SPAR's release): no hard braking, because a
# uniform accel in [-1, 1] would brake 16 m/s^2 as often as it drives 6 m/s^2 and never move.
EXPLORATION_LOW = np.array([-1.0, -0.125], dtype=np.float32)
EXPLORATION_HIGH = np.array([1.0, 1.0], dtype=np.float32)


@runtime_checkable
class Agent(Protocol):
    def act(self, observation: Any, info: Mapping[str, Any], deterministic: bool = False) -> np.ndarray:
        """The normalised action [steer, accel] in [-1, 1]^2 for this observation."""
        ...


@dataclasses.dataclass(frozen=True)
class AntiStall:
    """Below ``speed`` m/s the normalised accel of an action is at least ``accel``.

    SPAR's release floors the accel of every action its agents take when the car is nearly
    stopped, the learner's included: a policy that brakes to rest (the cheapest way to avoid
    penalties early in training) would otherwise sit until the stuck rule ends the episode, and
    a safety action that stopped the car near an edge could never hand control back (V_S <= l).
    The HJ shield's creep (``hjspar.wrappers.shield``) uses the same numbers. ``speed=0`` disables.
    """

    speed: float = 2.0
    accel: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"anti_stall.speed: expected a speed >= 0 m/s, got {self.speed}")
        if not 0 <= self.accel <= 1:
            raise ValueError(f"anti_stall.accel: expected a normalised accel in [0, 1], got {self.accel}")

    def apply(self, action: np.ndarray, speed: float) -> np.ndarray:
        """A float32 copy of ``action`` with its accel floored when ``speed`` is below the threshold."""
        out = np.array(action, dtype=np.float32)
        if speed < self.speed:
            out[1] = max(float(out[1]), self.accel)
        return out


class Decision(NamedTuple):
    """What a learner's safety layer made of the action it was offered."""

    action: np.ndarray  # the action to apply
    intervened: bool  # whether it is the safety policy's, not the offered one
    value: float  # the learned safety value of the state (nan without a learned safety layer)
    hj_control: bool = False  # whether the intervention applied the HJ safe control (SPAR's variants)


class Learner(Protocol):
    """The training loop's view of a learning agent (``hjspar.training.Trainer``).

    Per step the trainer asks ``act_features`` for the learner's action (uniform exploration,
    floored by ``anti_stall``, and no safety layer of the learner's during the run's first
    random steps), lets ``decide`` apply the learner's own safety layer, steps the env, stores the
    transition and calls ``update`` on a minibatch.
    """

    anti_stall: AntiStall

    def act_features(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The learner's action for one observation vector (latent + speed)."""
        ...

    def decide(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        step: int,
        deterministic: bool = False,
        state: np.ndarray | None = None,
        l: float | None = None,
    ) -> Decision:
        """The action applied at training step ``step`` when ``action`` is offered at ``obs``
        (``deterministic``: the safety layer's evaluation mode). ``state``: the car's true
        [x, y, v, psi], which the HJ shield reads too, for a safety layer that consults the HJ
        value; ``l``: the signed distance to the edge there (the env's ``lx``, the replay row's
        l(x)), for a safety critic built on it; the others ignore them."""
        ...

    def update(self, batch: Batch, step: int) -> dict[str, float]:
        """One gradient update on a replay minibatch at training step ``step``; the losses."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...
