"""Dynamics models the solver knows, as small frozen dataclasses over the C++ models.

Each model gives f(x, u), the Hamiltonian max_u <f(x, u), p> (controls maximise the safety
value) and its maximiser, batched over NumPy states. To add a model, write its C++ struct in
``cpp/include/hjspar/dynamics.hpp`` (the comment there lists what it needs), bind it in
``cpp/bindings/register_dynamics.cpp`` and add a dataclass here.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from hjspar._native import core

__all__ = ["Dynamics", "DoubleIntegrator", "DubinsCar", "KinematicCar", "dynamics_from_dict"]


class Dynamics:
    """Base class: the state and control layout and the batched model functions."""

    state_names: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]

    @property
    def core(self) -> Any:
        """The C++ model the solver runs."""
        raise NotImplementedError

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def control_dim(self) -> int:
        return len(self.control_names)

    def f(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Time derivative f(x, u) for states (N, state_dim) and controls (N, control_dim)."""
        return self.core.f(np.atleast_2d(states), np.atleast_2d(controls))

    def hamiltonian(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        return self.core.hamiltonian(np.atleast_2d(states), np.atleast_2d(costates))

    def optimal_control(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        """The control maximising <f(x, u), p> (the safe control for a costate p = grad V)."""
        return self.core.optimal_control(np.atleast_2d(states), np.atleast_2d(costates))

    def to_dict(self) -> dict:
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        return {"model": type(self).__name__, "params": _jsonable(fields)}


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def _from_jsonable(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_from_jsonable(v) for v in value)
    if value in ("inf", "-inf"):
        return float(value)
    return value


def _check_bounds(name: str, bounds: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(b) for b in bounds)
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        raise ValueError(f"{name}: expected (lo, hi) with lo <= hi, got {bounds}")
    return lo, hi


@dataclasses.dataclass(frozen=True)
class DoubleIntegrator(Dynamics):
    """x' = v, v' = a with |a| <= max_accel. State (x, v), control (a,)."""

    max_accel: float = 1.0
    state_names: ClassVar[tuple[str, ...]] = ("x", "v")
    control_names: ClassVar[tuple[str, ...]] = ("a",)

    @cached_property
    def core(self) -> Any:
        return core.DoubleIntegrator(float(self.max_accel))


@dataclasses.dataclass(frozen=True)
class DubinsCar(Dynamics):
    """Dubins car at constant speed. State (x, y, theta), control (w,), |w| <= max_turn_rate."""

    speed: float = 1.0
    max_turn_rate: float = 1.0
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    control_names: ClassVar[tuple[str, ...]] = ("turn_rate",)

    @cached_property
    def core(self) -> Any:
        return core.DubinsCar(float(self.speed), float(self.max_turn_rate))


@dataclasses.dataclass(frozen=True)
class KinematicCar(Dynamics):
    """The SPAR paper's kinematic car (Eq. 7), state (x, y, v, psi), control (a, delta).

    x' = v cos(psi), y' = v sin(psi), v' = a, psi' = v tan(delta) / L. ``speed_bounds`` (optional)
    stops braking at the lower speed and throttle at the upper one, so the car comes to rest
    instead of reversing; ``None`` leaves v' = a everywhere.
    """

    wheelbase: float = 3.0
    accel_bounds: tuple[float, float] = (-16.0, 6.0)
    steer_bounds: tuple[float, float] = (-0.35, 0.35)
    speed_bounds: tuple[float, float] | None = None
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "v", "psi")
    control_names: ClassVar[tuple[str, ...]] = ("a", "delta")

    def __post_init__(self) -> None:
        _check_bounds("KinematicCar.accel_bounds", self.accel_bounds)
        _check_bounds("KinematicCar.steer_bounds", self.steer_bounds)
        if self.speed_bounds is not None:
            _check_bounds("KinematicCar.speed_bounds", self.speed_bounds)

    @cached_property
    def core(self) -> Any:
        v_lo, v_hi = self.speed_bounds if self.speed_bounds is not None else (-math.inf, math.inf)
        return core.KinematicCar(
            float(self.wheelbase),
            *(float(a) for a in self.accel_bounds),
            *(float(d) for d in self.steer_bounds),
            float(v_lo),
            float(v_hi),
        )


_MODELS: dict[str, type[Dynamics]] = {
    cls.__name__: cls for cls in (DoubleIntegrator, DubinsCar, KinematicCar)
}


def dynamics_from_dict(d: dict) -> Dynamics:
    """Rebuilds a model from :meth:`Dynamics.to_dict` output (as stored in value files)."""
    try:
        cls = _MODELS[d["model"]]
    except KeyError as err:
        raise ValueError(f"unknown dynamics model {d.get('model')!r}; known: {sorted(_MODELS)}") from err
    params = {k: _from_jsonable(v) for k, v in d.get("params", {}).items()}
    return cls(**params)
