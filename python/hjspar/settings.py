"""Solver settings: which schemes the level-set solver runs, with accuracy presets."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

from hjspar._native import core

UpwindScheme = Literal["first_order", "eno2", "weno3", "weno5"]
Dissipation = Literal["global", "local"]
AvoidMode = Literal["min_with_l", "min_hamiltonian", "none"]
Accuracy = Literal["low", "medium", "high", "very_high"]

# hj_reachability's presets: spatial scheme and TVD Runge-Kutta order.
_PRESETS: dict[str, tuple[UpwindScheme, int]] = {
    "low": ("first_order", 1),
    "medium": ("eno2", 2),
    "high": ("weno3", 3),
    "very_high": ("weno5", 3),
}


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """How to integrate dV/dtau = H(x, grad V) backwards in time.

    Attributes:
        upwind_scheme: one-sided derivative approximation (first order, ENO2, WENO3, WENO5).
        time_integrator_order: order of the TVD Runge-Kutta scheme (1, 2 or 3).
        dissipation: Lax-Friedrichs dissipation. ``"global"`` bounds |dH/dp_i| over every
            costate at each node (hj_reachability's global_lax_friedrichs); ``"local"`` over the
            node's own one-sided gradients (less smearing, same CFL step).
        cfl: CFL number in (0, 1]; the step is cfl / max_x sum_i alpha_i(x) / dx_i.
        avoid: ``"min_with_l"`` applies V <- min(V, l) after each step (the HJI variational
            inequality); ``"min_hamiltonian"`` integrates min(H, 0) instead (hj_reachability's
            backwards_reachable_tube); ``"none"`` solves the plain PDE.
        convergence_tolerance: when solving to convergence, stop once max |dV|/dtau, measured
            over the last ``convergence_window`` seconds of look-back, is below this (value units
            per second). The window lets through the tiny limit cycles that ENO/WENO stencil
            switching sustains near kinks of V while still catching real drift.
        convergence_window: seconds of look-back between convergence checks.
        convergence_floor: the convergence test ignores nodes where V stays below this (deep
            in the failure set values may keep sliding, fed by extrapolated grid edges, without
            affecting the safe set); ``-inf`` counts every node.
        max_horizon: give up converging at this look-back time (seconds).
        dtype: ``"float32"`` (default) or ``"float64"``.
    """

    upwind_scheme: UpwindScheme = "weno5"
    time_integrator_order: int = 3
    dissipation: Dissipation = "global"
    cfl: float = 0.75
    avoid: AvoidMode = "min_with_l"
    convergence_tolerance: float = 1e-3
    convergence_window: float = 0.5
    convergence_floor: float = -math.inf
    max_horizon: float = 100.0
    dtype: Literal["float32", "float64"] = "float32"

    def __post_init__(self) -> None:
        if self.upwind_scheme not in ("first_order", "eno2", "weno3", "weno5"):
            raise ValueError(f"SolverSettings.upwind_scheme: unknown scheme {self.upwind_scheme!r}")
        if self.time_integrator_order not in (1, 2, 3):
            raise ValueError("SolverSettings.time_integrator_order must be 1, 2 or 3")
        if self.dissipation not in ("global", "local"):
            raise ValueError(
                f"SolverSettings.dissipation: expected 'global' or 'local', got {self.dissipation!r}"
            )
        if not (0.0 < self.cfl <= 1.0):
            raise ValueError(f"SolverSettings.cfl must lie in (0, 1], got {self.cfl}")
        if self.avoid not in ("min_with_l", "min_hamiltonian", "none"):
            raise ValueError(f"SolverSettings.avoid: unknown mode {self.avoid!r}")
        if not (self.convergence_tolerance > 0 and math.isfinite(self.convergence_tolerance)):
            raise ValueError("SolverSettings.convergence_tolerance must be positive and finite")
        if not (self.convergence_window > 0 and math.isfinite(self.convergence_window)):
            raise ValueError("SolverSettings.convergence_window must be positive and finite")
        if math.isnan(self.convergence_floor):
            raise ValueError("SolverSettings.convergence_floor must not be NaN")
        if not (self.max_horizon > 0 and math.isfinite(self.max_horizon)):
            raise ValueError("SolverSettings.max_horizon must be positive and finite")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"SolverSettings.dtype must be 'float32' or 'float64', got {self.dtype!r}")

    @classmethod
    def with_accuracy(cls, accuracy: Accuracy, **overrides: object) -> SolverSettings:
        """Presets as in hj_reachability: low = first order + RK1, medium = ENO2 + RK2,
        high = WENO3 + RK3, very_high = WENO5 + RK3. Other fields may be overridden."""
        try:
            scheme, order = _PRESETS[accuracy]
        except KeyError as err:
            raise ValueError(f"unknown accuracy {accuracy!r}; choose one of {sorted(_PRESETS)}") from err
        return cls(upwind_scheme=scheme, time_integrator_order=order, **overrides)  # type: ignore[arg-type]

    @property
    def numpy_dtype(self) -> np.dtype:
        return np.dtype(self.dtype)

    def to_config(self) -> core.SolverConfig:
        cfg = core.SolverConfig()
        cfg.upwind = getattr(core.UpwindScheme, self.upwind_scheme)
        cfg.rk_order = self.time_integrator_order
        cfg.dissipation = core.Dissipation.global_ if self.dissipation == "global" else core.Dissipation.local
        cfg.cfl = self.cfl
        cfg.avoid = getattr(core.AvoidMode, self.avoid)
        cfg.convergence_tolerance = self.convergence_tolerance
        cfg.convergence_window = self.convergence_window
        cfg.convergence_floor = self.convergence_floor
        cfg.max_horizon = self.max_horizon
        return cfg

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SolverSettings:
        return cls(**d)
