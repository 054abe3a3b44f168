"""The HJ safety shield: least-restrictive switching to the optimal safe control (paper, Eq. 5).

At every step the shield looks up the circuit's safety value V at the car's *true* state
(x, y, v, psi from the simulator, never from the camera). When V < margin (or V is NaN, or the
state is off every grid) it replaces the agent's action with the optimal safe control of the
nominal model (Eq. 7's bang-bang on the signs of dV/dv and dV/dpsi, as normalised
[steer, accel]); otherwise the agent's action passes through untouched.

Keys added to ``info`` (reset and step), all describing the returned observation's state except
where noted:

- ``hj_value``: V at the car's state (float; negative is unsafe, off-grid states are negative);
- ``safe_action``: the optimal safe action there (float32 (2,)); what the shield would apply;
- ``intervened``: whether the action applied on *this step* was the shield's (False on reset);
- ``agent_action`` and ``applied_action``: this step's requested and executed actions.

A NaN (or infinite) action is an error, whatever V is: ``step`` raises ValueError before the
shield decides anything. Replacing it when V < margin and passing it on otherwise would make the
same agent bug fail in one state and vanish in the next.

Creeping instead of stopping. Since V(x) <= l(x) (V is the worst distance to the edge from now
on), a car that the safe control has braked to rest closer than ``margin`` to an edge has
V < margin whatever it does next: the shield would hold it there until the env's stuck rule ends
the episode. So below ``creep_speed`` the shield's action never brakes: it applies at least
``creep_accel`` and keeps the value's steering, which turns the rolling car away from the edge
until V >= margin hands control back. ``creep_speed=0`` gives the pure bang-bang control of
Eq. 7 (the paper's wording); ``hjspar-sweep --creep-speed 0`` measures the difference.
"""

from __future__ import annotations

import math
import os
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper

from hjspar.track import Track
from hjspar.track_value import TrackValue, load_track_value

__all__ = ["SafetyShield", "VectorSafetyShield", "resolve_value", "safe_actions"]

ValueLike = TrackValue | str | os.PathLike[str]


def resolve_value(value: ValueLike) -> TrackValue:
    """A TrackValue as given, or loaded from an ``hjspar-solve`` output file."""
    if isinstance(value, TrackValue):
        return value
    if isinstance(value, (str, os.PathLike)):
        return load_track_value(value)
    raise TypeError(f"value: expected a TrackValue or a path to one, got {type(value).__name__}")


def _check_margin(margin: float) -> float:
    margin = float(margin)
    if not math.isfinite(margin):
        raise ValueError(f"margin: expected a finite number of metres, got {margin}")
    return margin


def safe_actions(
    value: TrackValue, states: np.ndarray, creep_speed: float, creep_accel: float
) -> tuple[np.ndarray, np.ndarray]:
    """V and the shield's action at world states (N, 4): Eq. 7's optimal safe control, except
    that below ``creep_speed`` m/s the normalised accel is at least ``creep_accel``."""
    v, _, safe = value.query(states)
    safe = safe.astype(np.float32)
    slow = states[:, 2] < creep_speed
    safe[slow, 1] = np.maximum(safe[slow, 1], creep_accel)
    return v, safe


def _check_finite_actions(actions: np.ndarray) -> None:
    """The shield's rule for a NaN action: refused, whether or not it would intervene."""
    if not np.all(np.isfinite(actions)):
        raise ValueError(
            f"action: expected finite numbers, got {actions.tolist()}; the shield refuses a NaN or "
            "infinite action whatever the value (it never stands in for one)"
        )


def _check_creep(creep_speed: float, creep_accel: float) -> tuple[float, float]:
    if not (math.isfinite(creep_speed) and creep_speed >= 0):
        raise ValueError(f"creep_speed: expected a speed >= 0 m/s, got {creep_speed}")
    if not 0 <= creep_accel <= 1:
        raise ValueError(f"creep_accel: expected a normalised accel in [0, 1], got {creep_accel}")
    return float(creep_speed), float(creep_accel)


def _check_same_track(env_track: Any, value: TrackValue) -> None:
    """The value must have been solved for the circuit the env drives."""
    driven = Track(env_track)
    if driven.fingerprint != value.track.fingerprint:
        raise ValueError(
            f"value: solved for track {value.track.source!r} ({value.track.length:.1f} m), but the env "
            f"drives {driven.source!r} ({driven.length:.1f} m); solve this track with hjspar-solve"
        )


class SafetyShield(gym.Wrapper[Any, np.ndarray, Any, np.ndarray], gym.utils.RecordConstructorArgs):
    """Overrides the agent's action with the HJ safe control whenever V(x) < ``margin``.

    Args:
        env: a racing env (``hjspar/Thruxton-v0``, ``hjspar/Racing-v0`` or anything wrapping
            one); its ``info["state"]`` is the true [x, y, v, psi].
        value: the circuit's safety value (``hjspar-solve``'s output), loaded or as a path.
        margin: eps in metres; the paper's SafeSAC and SafeRandom use 4.2.
        creep_speed: m/s below which the safe action does not brake (module docstring); 0
            disables.
        creep_accel: the least normalised accel of the safe action below ``creep_speed``.

    The switching rule is the paper's: the shield acts exactly when V(x) < margin. A NaN or
    infinite action raises ValueError in either case (module docstring).

    The spaces are the env's, so any Gymnasium agent (Stable-Baselines3, CleanRL) runs inside it
    unchanged. See the module docstring for the ``info`` keys.
    """

    def __init__(
        self,
        env: gym.Env,
        value: ValueLike,
        margin: float = 4.2,
        creep_speed: float = 2.0,
        creep_accel: float = 0.3,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, value=value, margin=margin, creep_speed=creep_speed, creep_accel=creep_accel
        )
        super().__init__(env)
        self.value = resolve_value(value)
        self.margin = _check_margin(margin)
        self.creep_speed, self.creep_accel = _check_creep(creep_speed, creep_accel)
        _check_same_track(env.unwrapped.track, self.value)  # type: ignore[attr-defined]
        self._hj_value = math.nan
        self._safe_action = np.zeros(2, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._look_up(info)
        zero = np.zeros(2, dtype=np.float32)
        return obs, self._annotate(info, intervened=False, agent_action=zero, applied_action=zero)

    def step(self, action: np.ndarray) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        agent_action = np.asarray(action, dtype=np.float32)
        _check_finite_actions(agent_action)
        intervene = self.intervenes()
        applied = self._safe_action.copy() if intervene else agent_action
        obs, reward, terminated, truncated, info = self.env.step(applied)
        self._look_up(info)
        info = self._annotate(info, intervened=intervene, agent_action=agent_action, applied_action=applied)
        return obs, reward, terminated, truncated, info

    def intervenes(self) -> bool:
        """Whether the shield overrides the agent at the current state: V < margin, or no value."""
        return not self._hj_value >= self.margin  # NaN compares False

    @property
    def hj_value(self) -> float:
        """V at the car's current state."""
        return self._hj_value

    def _look_up(self, info: dict[str, Any]) -> None:
        state = np.asarray(info["state"], dtype=np.float64)[None, :]
        v, safe = safe_actions(self.value, state, self.creep_speed, self.creep_accel)
        self._hj_value = float(v[0])
        self._safe_action = safe[0]

    def _annotate(
        self, info: dict[str, Any], *, intervened: bool, agent_action: np.ndarray, applied_action: np.ndarray
    ) -> dict[str, Any]:
        info["hj_value"] = self._hj_value
        info["safe_action"] = self._safe_action.copy()
        info["intervened"] = intervened
        info["agent_action"] = agent_action
        info["applied_action"] = applied_action
        return info


class VectorSafetyShield(VectorWrapper):
    """:class:`SafetyShield` for the vectorised env (``gymnasium.make_vec("hjspar/...")``).

    One batched lookup per step for all sub-envs. A sub-env that finished on the previous step
    resets on this one (``NEXT_STEP`` autoreset) and ignores its action, so it is never counted
    as an intervention. ``infos`` get ``hj_value`` (N,), ``safe_action`` (N, 2), ``intervened``
    (N,) bool, ``agent_action`` and ``applied_action`` (N, 2).
    """

    def __init__(
        self,
        env: VectorEnv,
        value: ValueLike,
        margin: float = 4.2,
        creep_speed: float = 2.0,
        creep_accel: float = 0.3,
    ) -> None:
        super().__init__(env)
        self.value = resolve_value(value)
        self.margin = _check_margin(margin)
        self.creep_speed, self.creep_accel = _check_creep(creep_speed, creep_accel)
        _check_same_track(env.unwrapped.track, self.value)  # type: ignore[attr-defined]
        n = self.num_envs
        self._hj_value = np.full(n, np.nan)
        self._safe_action = np.zeros((n, 2), dtype=np.float32)
        self._resetting = np.zeros(n, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self._look_up(infos)
        self._resetting[:] = False
        zeros = np.zeros((self.num_envs, 2), dtype=np.float32)
        return obs, self._annotate(infos, np.zeros(self.num_envs, dtype=bool), zeros, zeros)

    def step(self, actions: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        agent_actions = np.asarray(actions, dtype=np.float32)
        _check_finite_actions(agent_actions)
        intervene = ~(self._hj_value >= self.margin) & ~self._resetting
        applied = np.where(intervene[:, None], self._safe_action, agent_actions).astype(np.float32)
        obs, rewards, terminated, truncated, infos = self.env.step(applied)
        self._look_up(infos)
        self._resetting = np.asarray(terminated) | np.asarray(truncated)
        return obs, rewards, terminated, truncated, self._annotate(infos, intervene, agent_actions, applied)

    def _look_up(self, infos: dict[str, Any]) -> None:
        states = np.asarray(infos["state"], dtype=np.float64)
        self._hj_value, self._safe_action = safe_actions(
            self.value, states, self.creep_speed, self.creep_accel
        )

    def _annotate(
        self, infos: dict[str, Any], intervened: np.ndarray, agent: np.ndarray, applied: np.ndarray
    ) -> dict[str, Any]:
        infos["hj_value"] = self._hj_value.copy()
        infos["safe_action"] = self._safe_action.copy()
        infos["intervened"] = intervened
        infos["agent_action"] = agent
        infos["applied_action"] = applied
        return infos
