"""Dynamics models the solver knows, as small frozen dataclasses over the C++ models.

Each model gives f(x, u, d), the Hamiltonian max_u min_d <f(x, u, d), p> (controls maximise the
safety value, a bounded disturbance minimises it), its maximiser and the worst disturbance,
batched over NumPy states. A model without a disturbance has ``disturbance_dim == 0``.

To add a model without C++, write it as :class:`ControlAffine` (x' = f(x) + G(x) u + H(x) d from
NumPy functions; the solver samples them on the grid). To add a built-in one, write its C++
struct in ``cpp/solver/include/hjspar/dynamics.hpp`` (the comment there lists what it needs),
bind it in ``cpp/bindings/register_dynamics.cpp`` and add a dataclass here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from hjspar._native import core

__all__ = [
    "Dynamics",
    "DoubleIntegrator",
    "DubinsCar",
    "KinematicCar",
    "ControlAffine",
    "dynamics_from_dict",
]


class Dynamics:
    """Base class: the state, control and disturbance layout and the batched model functions."""

    state_names: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]
    disturbance_names: ClassVar[tuple[str, ...]] = ()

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

    @property
    def disturbance_dim(self) -> int:
        return len(self.disturbance_names)

    def f(
        self, states: np.ndarray, controls: np.ndarray, disturbances: np.ndarray | None = None
    ) -> np.ndarray:
        """Time derivative f(x, u, d) for states (N, state_dim), controls (N, control_dim) and
        disturbances (N, disturbance_dim); no disturbances means d = 0."""
        if disturbances is None:
            return self.core.f(np.atleast_2d(states), np.atleast_2d(controls))
        d = np.asarray(disturbances, dtype=np.float64).reshape(-1, self.disturbance_dim)
        return self.core.f(np.atleast_2d(states), np.atleast_2d(controls), d)

    def hamiltonian(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        """H(x, p) = max_u min_d <f(x, u, d), p>."""
        return self.core.hamiltonian(np.atleast_2d(states), np.atleast_2d(costates))

    def optimal_control(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        """The control maximising min_d <f(x, u, d), p> (the safe control for p = grad V)."""
        return self.core.optimal_control(np.atleast_2d(states), np.atleast_2d(costates))

    def worst_disturbance(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        """The disturbance minimising <f(x, u, d), p>: (N, disturbance_dim), (N, 0) if none."""
        return self.core.worst_disturbance(np.atleast_2d(states), np.atleast_2d(costates))

    # What hjspar.solve asks of a model: its state count on a grid, the extra memory the solve
    # needs for it, and the solve itself (built-in models run their C++ struct).
    def _check_grid(self, grid: Any) -> None:
        if grid.ndim != self.state_dim:
            raise ValueError(
                f"solve: the grid has {grid.ndim} axes but {type(self).__name__} has "
                f"{self.state_dim} states {self.state_names}"
            )

    def _solve_bytes(self, grid: Any, dtype: np.dtype) -> int:
        return 0

    def _solve(self, grid: Any, l: np.ndarray, horizons: list[float], config: Any, progress: Any) -> Any:
        return core.solve(self.core, grid._core, l, horizons, config, progress)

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

    x' = v cos(psi) - w sin(psi), y' = v sin(psi) + w cos(psi), v' = a + d_a,
    psi' = v tan(delta) / L + d_psi. ``speed_bounds`` (optional) stops braking at the lower speed
    and throttle at the upper one (and the disturbance's push past them), so the car comes to
    rest instead of reversing; ``None`` leaves v' = a + d_a everywhere.

    The disturbance (d_a, d_psi, w), which minimises the value, is bounded by
    ``accel_disturbance`` (m/s^2, an error of v'), ``yaw_rate_disturbance`` (rad/s, an error of
    psi') and ``lateral_velocity_disturbance`` (m/s, a sideways slip), each (lo, hi). Each box may
    grow with speed: the ``..._per_speed`` pairs add |v| times themselves to (lo, hi) (per m/s of
    speed: 1/s for d_a, rad/m for d_psi, a curvature error, and rad for w, a sideslip angle), so
    at speed v the box is (lo + |v| lo_per_speed, hi + |v| hi_per_speed). All are zero by default:
    the nominal car, whose values are exactly those of the car without them.
    """

    wheelbase: float = 3.0
    accel_bounds: tuple[float, float] = (-16.0, 6.0)
    steer_bounds: tuple[float, float] = (-0.35, 0.35)
    speed_bounds: tuple[float, float] | None = None
    accel_disturbance: tuple[float, float] = (0.0, 0.0)
    yaw_rate_disturbance: tuple[float, float] = (0.0, 0.0)
    lateral_velocity_disturbance: tuple[float, float] = (0.0, 0.0)
    accel_disturbance_per_speed: tuple[float, float] = (0.0, 0.0)
    yaw_rate_disturbance_per_speed: tuple[float, float] = (0.0, 0.0)
    lateral_velocity_disturbance_per_speed: tuple[float, float] = (0.0, 0.0)
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "v", "psi")
    control_names: ClassVar[tuple[str, ...]] = ("a", "delta")
    disturbance_names: ClassVar[tuple[str, ...]] = ("d_a", "d_psi", "w")
    _DISTURBANCES: ClassVar[tuple[str, ...]] = (
        "accel_disturbance",
        "yaw_rate_disturbance",
        "lateral_velocity_disturbance",
    )
    _PER_SPEED: ClassVar[tuple[str, ...]] = (
        "accel_disturbance_per_speed",
        "yaw_rate_disturbance_per_speed",
        "lateral_velocity_disturbance_per_speed",
    )

    def __post_init__(self) -> None:
        _check_bounds("KinematicCar.accel_bounds", self.accel_bounds)
        _check_bounds("KinematicCar.steer_bounds", self.steer_bounds)
        if self.speed_bounds is not None:
            _check_bounds("KinematicCar.speed_bounds", self.speed_bounds)
        for name in self._DISTURBANCES + self._PER_SPEED:
            lo, hi = _check_bounds(f"KinematicCar.{name}", getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"KinematicCar.{name}: expected finite (lo, hi), got {getattr(self, name)}")

    @property
    def has_disturbance(self) -> bool:
        return any(b != 0 for name in self._DISTURBANCES + self._PER_SPEED for b in getattr(self, name))

    def disturbance_box(self, speed: float) -> tuple[tuple[float, float], ...]:
        """The (lo, hi) boxes of (d_a, d_psi, w) at ``speed`` (before the speed bounds' cut of d_a)."""
        v = abs(float(speed))
        return tuple(
            (lo + v * s_lo, hi + v * s_hi)
            for (lo, hi), (s_lo, s_hi) in zip(
                (getattr(self, n) for n in self._DISTURBANCES),
                (getattr(self, n) for n in self._PER_SPEED),
                strict=True,
            )
        )

    @cached_property
    def core(self) -> Any:
        v_lo, v_hi = self.speed_bounds if self.speed_bounds is not None else (-math.inf, math.inf)
        car = core.KinematicCar(
            float(self.wheelbase),
            *(float(a) for a in self.accel_bounds),
            *(float(d) for d in self.steer_bounds),
            float(v_lo),
            float(v_hi),
        )
        if not self.has_disturbance:
            return car
        boxes = [tuple(float(b) for b in getattr(self, name)) for name in self._DISTURBANCES]
        slopes = [tuple(float(b) for b in getattr(self, name)) for name in self._PER_SPEED]
        return car.with_disturbance(
            [lo for lo, _ in boxes],
            [hi for _, hi in boxes],
            [lo for lo, _ in slopes],
            [hi for _, hi in slopes],
        )

    def to_dict(self) -> dict:
        """As the base class, without zero disturbance boxes: a nominal car's dict (and so its
        value files' metadata) is what it was before the car had a disturbance."""
        d = super().to_dict()
        for name in self._DISTURBANCES + self._PER_SPEED:
            if all(b == 0 for b in getattr(self, name)):
                del d["params"][name]
        return d


StateFunction = Callable[[np.ndarray], np.ndarray]
Box = tuple[Sequence[float], Sequence[float]]


class ControlAffine(Dynamics):
    """A model from NumPy functions: x' = f(x) + G(x) u + H(x) d, u and d in boxes.

    ``f``, ``G`` and ``H`` are vectorised functions of states of shape (N, n) returning (N, n),
    (N, n, m) and (N, n, k) (a result that does not depend on the state may drop the leading
    axis: (n,), (n, m), (n, k)). ``control_bounds`` is (lo, hi), two length-m sequences; the
    controls maximise the value. ``H`` with ``disturbance_bounds`` (two length-k sequences) adds
    a disturbance that minimises it (hj_reachability's ``ControlAndDisturbanceAffineDynamics``
    with control mode "max" and disturbance mode "min"). ``state_names`` is optional; without it
    the state count is the grid's.

    ``hjspar.solve`` samples f, G and H once at every grid node (in the solve's dtype) and runs
    the same C++ sweeps as the built-in models. The samples cost up to
    ``(n + n m + n k) x cells x itemsize`` bytes (:meth:`sample_bytes`; entries that are the same
    at every node, zero ones included, cost nothing), checked with the rest of the solve's
    memory before it starts. Its dissipation bound is hj_reachability's, |f_i| + sum_j |G_ij|
    max|u_j| + sum_j |H_ij| max|d_j|, for "global" and "local" alike. Queries (``f``,
    ``hamiltonian``, ``optimal_control``, ``worst_disturbance``) call the functions at the query
    states. The functions are Python code, so values solved with it cannot be saved to a value
    file (save the arrays yourself).
    """

    def __init__(
        self,
        f: StateFunction,
        G: StateFunction,
        H: StateFunction | None = None,
        control_bounds: Box | None = None,
        disturbance_bounds: Box | None = None,
        state_names: Sequence[str] | None = None,
    ) -> None:
        for name, fn in (("f", f), ("G", G), ("H", H)):
            if fn is not None and not callable(fn):
                raise TypeError(
                    f"ControlAffine: {name} must be a function of states (N, n), got {type(fn).__name__}"
                )
        if control_bounds is None:
            raise ValueError("ControlAffine: control_bounds is required: (lo, hi), two length-m sequences")
        if (H is None) != (disturbance_bounds is None):
            raise ValueError("ControlAffine: H and disturbance_bounds go together: give both or neither")
        self._f, self._G, self._H = f, G, H
        self.control_lo, self.control_hi = _check_box("control_bounds", control_bounds)
        if disturbance_bounds is None:
            self.disturbance_lo = self.disturbance_hi = np.zeros(0)
        else:
            self.disturbance_lo, self.disturbance_hi = _check_box("disturbance_bounds", disturbance_bounds)
        self._names = None if state_names is None else tuple(str(n) for n in state_names)

    # --- layout --------------------------------------------------------------------------
    @property  # type: ignore[override]
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        if self._names is None:
            raise ValueError("ControlAffine: the state count comes from the grid; pass state_names to fix it")
        return self._names

    @property  # type: ignore[override]
    def control_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(f"u{j}" for j in range(len(self.control_lo)))

    @property  # type: ignore[override]
    def disturbance_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(f"d{j}" for j in range(len(self.disturbance_lo)))

    @property
    def core(self) -> Any:
        raise TypeError("ControlAffine has no fixed C++ model: hjspar.solve samples it on the grid")

    def to_dict(self) -> dict:
        raise TypeError(
            "ControlAffine: its f, G and H are Python code, which a value file does not store; "
            "save the values array yourself (np.save)"
        )

    # --- the functions, checked ---------------------------------------------------------
    def _states(self, states: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        if s.ndim != 2 or (self._names is not None and s.shape[1] != len(self._names)):
            n = "n" if self._names is None else len(self._names)
            raise ValueError(f"ControlAffine: states: expected shape (N, {n}), got {np.shape(states)}")
        return s

    def _call(self, name: str, states: np.ndarray, tail: tuple[int, ...]) -> np.ndarray:
        fn = {"f": self._f, "G": self._G, "H": self._H}[name]
        n_states = states.shape[0]
        expected = (n_states, *tail)
        out = np.asarray(fn(states))
        if not np.issubdtype(out.dtype, np.number) or np.iscomplexobj(out):
            raise ValueError(f"ControlAffine: {name} returned dtype {out.dtype}, expected real numbers")
        if out.shape == tail:  # the same at every state
            out = np.broadcast_to(out, expected)
        if out.shape != expected:
            raise ValueError(
                f"ControlAffine: {name} returned shape {out.shape} for states of shape {states.shape}, "
                f"expected {expected}"
            )
        if not np.isfinite(out).all():
            bad = ~np.isfinite(out.reshape(n_states, -1)).all(axis=1)
            raise ValueError(
                f"ControlAffine: {name} is not finite (NaN or inf) at state {states[np.argmax(bad)].tolist()}"
            )
        return out

    def _terms(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = states.shape[1]
        f = self._call("f", states, (n,))
        G = self._call("G", states, (n, len(self.control_lo)))
        if self._H is None:
            return f, G, np.zeros((states.shape[0], n, 0))
        return f, G, self._call("H", states, (n, len(self.disturbance_lo)))

    # --- queries ----------------------------------------------------------------------------
    def f(
        self, states: np.ndarray, controls: np.ndarray, disturbances: np.ndarray | None = None
    ) -> np.ndarray:
        s = self._states(states)
        f, G, H = self._terms(s)
        out = f + np.einsum("nij,nj->ni", G, np.atleast_2d(controls))
        if disturbances is not None:
            out = out + np.einsum("nij,nj->ni", H, np.atleast_2d(disturbances))
        return out

    def _switching(self, states: np.ndarray, costates: np.ndarray) -> tuple[np.ndarray, ...]:
        s = self._states(states)
        p = np.atleast_2d(np.asarray(costates, dtype=np.float64))
        if p.shape != s.shape:
            raise ValueError(f"ControlAffine: costates: expected shape {s.shape}, got {p.shape}")
        f, G, H = self._terms(s)
        return np.einsum("ni,ni->n", f, p), np.einsum("nij,ni->nj", G, p), np.einsum("nij,ni->nj", H, p)

    def hamiltonian(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        drift, s_u, s_d = self._switching(states, costates)
        best = np.maximum(self.control_lo * s_u, self.control_hi * s_u).sum(axis=1)
        worst = np.minimum(self.disturbance_lo * s_d, self.disturbance_hi * s_d).sum(axis=1)
        return drift + best + worst

    def optimal_control(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        _, s_u, _ = self._switching(states, costates)
        return np.where(s_u >= 0, self.control_hi, self.control_lo)

    def worst_disturbance(self, states: np.ndarray, costates: np.ndarray) -> np.ndarray:
        _, _, s_d = self._switching(states, costates)
        return np.where(s_d >= 0, self.disturbance_lo, self.disturbance_hi)

    # --- the solve ----------------------------------------------------------------------------
    def _check_grid(self, grid: Any) -> None:
        if self._names is not None and grid.ndim != len(self._names):
            raise ValueError(
                f"solve: the grid has {grid.ndim} axes but the ControlAffine model has {self._names}"
            )
        if not 1 <= grid.ndim <= core.control_affine_max_states:
            raise ValueError(
                f"solve: ControlAffine models may have 1 to {core.control_affine_max_states} states, "
                f"the grid has {grid.ndim} axes"
            )

    def sample_bytes(self, grid: Any, dtype: np.dtype | str = "float32") -> int:
        """The most the samples of f, G and H on ``grid`` take (every entry varying)."""
        n = grid.ndim
        entries = n * (1 + len(self.control_lo) + len(self.disturbance_lo))
        return entries * (grid.size + core.control_affine_padding) * np.dtype(dtype).itemsize

    def _solve_bytes(self, grid: Any, dtype: np.dtype) -> int:
        return self.sample_bytes(grid, dtype)

    def _solve(self, grid: Any, l: np.ndarray, horizons: list[float], config: Any, progress: Any) -> Any:
        terms = _sample(self, grid, l.dtype)
        return core.solve_control_affine(
            grid._core,
            l,
            horizons,
            config,
            progress,
            terms,
            self.control_lo.tolist(),
            self.control_hi.tolist(),
            self.disturbance_lo.tolist(),
            self.disturbance_hi.tolist(),
        )


def _check_box(name: str, bounds: Box) -> tuple[np.ndarray, np.ndarray]:
    what = (
        f"ControlAffine: {name}: expected (lo, hi), two equal-length sequences of finite numbers "
        "with lo <= hi"
    )
    try:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what}, got {bounds!r}") from err
    if lo.ndim != 1 or lo.shape != hi.shape or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"{what}, got {bounds!r}")
    if np.any(lo > hi):
        raise ValueError(f"{what}, got {bounds!r}")
    if name == "control_bounds" and lo.size == 0:
        raise ValueError(f"{what} (at least one control), got {bounds!r}")
    return lo, hi


def _grid_slabs(grid: Any, target_states: int = 1 << 18) -> Iterator[tuple[int, np.ndarray]]:
    """The grid's node states in row-major slabs of whole lines, about target_states each."""
    coords = grid.coordinate_vectors
    inner = int(np.prod(grid.shape[1:], dtype=np.int64))
    rows = max(1, target_states // max(inner, 1))
    rest = np.meshgrid(*coords[1:], indexing="ij")
    rest_flat = np.stack([r.ravel() for r in rest], axis=-1) if rest else np.zeros((1, 0))
    for start in range(0, grid.shape[0], rows):
        first = coords[0][start : start + rows]
        states = np.empty((len(first) * inner, grid.ndim))
        states[:, 0] = np.repeat(first, inner)
        states[:, 1:] = np.tile(rest_flat, (len(first), 1))
        yield start * inner, states


def _sample(model: ControlAffine, grid: Any, dtype: np.dtype) -> list[tuple[int, int, int, Any]]:
    """(kind, row, col, value) for every entry of f (kind 0), G (1) and H (2) that is not zero
    everywhere: a float where it is the same at every node, else its samples (padded)."""
    padded = grid.size + core.control_affine_padding
    constant: dict[tuple[int, int, int], Any] = {}  # entry -> its value so far, while constant
    samples: dict[tuple[int, int, int], np.ndarray] = {}
    for offset, states in _grid_slabs(grid):
        f, G, H = model._terms(states)
        blocks = (f[:, :, None], G, H)
        for kind, block in enumerate(blocks):
            for (row, col), value in np.ndenumerate(block[0].astype(dtype)):
                key = (kind, row, col)
                column = block[:, row, col]
                if key not in samples:
                    if constant.setdefault(key, value) == value and np.all(column == column[0]):
                        continue  # still the same at every node so far
                    samples[key] = np.zeros(padded, dtype=dtype)
                    samples[key][:offset] = constant.pop(key)
                samples[key][offset : offset + len(states)] = column
    terms = [(kind, row, col, float(value)) for (kind, row, col), value in constant.items() if value != 0]
    terms += [(kind, row, col, array) for (kind, row, col), array in samples.items()]
    return terms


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
