"""Appendix A of the SPAR paper: does a model-free Q network learn the HJ safety value?

A DQN-style network Q(x, u) over a discrete control set is trained on transitions (x, u, x')
from a behaviour policy that ignores it (uniform states, uniform controls) with the discounted
safety Bellman target of the paper's Eq. 6,

    y = (1 - gamma) l(x) + gamma min{ l(x), max_u' Q'(x', u') },

and its sign is compared with the converged level-set value of hjspar's own solver. The study
varies the target-network rate tau and vanilla versus clipped double-Q (Figs. 5 and 6).

Read top to bottom: the configuration, the two systems, the ground truth and the evaluation
sets, the network and the Bellman target, one training run, and the study (every run, resumable,
in a process pool: ``runner``). Nothing here imports matplotlib; figures and tables are in
``appendix_a_report``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from torch import nn

import hjspar
from hjspar.experiments import runner
from hjspar.settings import Accuracy

SystemName = Literal["double_integrator", "dubins"]
SYSTEM_NAMES: tuple[SystemName, ...] = ("double_integrator", "dubins")
RUN_FORMAT_VERSION = 1
# RunConfig fields added after the first stored runs, with the value those runs were made with
# (a stored config without the field is read with it, so old runs stay valid and resumable).
FIELDS_ADDED_LATER: dict[str, object] = {
    "target_update_every": 1,
    "average_rate": 0.0,
    "grad_clip_norm": 0.0,
    "weight_decay": 0.0,
    "layer_norm": False,
    "residual_gradient": False,
    "bounded_by_margin": False,  # every run stored before the switch had the plain head
}


# ---------------------------------------------------------------------------------------------
# 1. Configuration
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One training run. The defaults are the issue's (and the paper's Appendix A) settings,
    with two choices the issue leaves open made by the study (results/appendix_a/README.md):
    the discount's cap and a Polyak-averaged evaluated network. The fields after
    ``eval_every`` are the knobs of that investigation; off by default except ``average_rate``.

    Attributes:
        system: ``"double_integrator"`` or ``"dubins"``.
        seed: seeds the network initialisation, the transitions and the minibatches.
        tau: target-network rate, Q' <- tau Q + (1 - tau) Q' after every update (1: no target
            network at all).
        double_q: clipped double-Q (two networks, the target bootstraps on their minimum).
        updates: gradient updates.
        batch_size: transitions per update.
        learning_rate: Adam's step size.
        hidden: hidden layer widths; ``()`` picks the system's paper size ([16, 16] for the
            double integrator, [32, 32, 32] for the Dubins car).
        dt: time step of a transition, seconds.
        buffer_size: transitions collected up front by the uniform behaviour policy.
        activation: of the hidden layers. ReLU (the default; the paper does not say) fits the
            kinks of the safety value better than tanh: on the double integrator, the tanh
            network's zero level set stays a smooth oval inside the true safe set.
        gamma_start: discount at update 0.
        gamma_halving_every: 1 - gamma halves after this many updates (Fisac et al.'s schedule).
        gamma_max: the discount never exceeds this. 0.985, not the issue's example 0.999: as
            gamma -> 1 the pull (1 - gamma) l(x) towards the true value fades (at gamma = 1
            every constant below min l is a fixed point too) and the learned value drifts
            pessimistic, while below 0.985 the discounted fixed point itself misclassifies
            more than 3 % of the double integrator's states (exact value iteration).
        eval_every: updates between evaluations (and one before training).
        target_update_every: the target network moves (by ``tau``) only every this many
            updates; with ``tau = 1`` that is DQN's periodic hard copy. 1: after every update.
        average_rate: rate of a Polyak average of the online weights, A <- rate Q + (1 - rate) A
            after every update, which is the network evaluated; it never enters the target.
            0: evaluate the online network itself. Adam at a constant step size never anneals,
            so the online weights keep fluctuating around the fixed point; 0.002 averages
            over about the last 500 updates.
        grad_clip_norm: clip the gradient to this global norm (0: no clipping).
        weight_decay: Adam's L2 penalty.
        layer_norm: normalise every hidden layer's pre-activations (LayerNorm with a learned
            gain and bias per unit) before the activation.
        residual_gradient: differentiate the loss through the bootstrapped V(x') as well
            (Baird's residual gradient; exact for deterministic transitions) instead of
            treating the target as a constant.
        bounded_by_margin: the Q head Q(x, u) = l(x) - softplus(net(x)_u), so that Q <= l(x)
            holds by construction, as it does for the true safety value; else Q = net(x)_u.
            l(x) is the known constraint the transitions already carry, so the learning stays
            model-free; the hidden layers are the issue's. None picks the system's default:
            on for the Dubins car, whose l = |(x, y)| - 1 is a cone the [32, 32, 32] network
            smooths on every backup (band 83.9 % instead of 72.1 %, 5 seeds), off for the
            double integrator, whose l = 1 - |x| is two planes and where the bound costs
            accuracy (results/appendix_a/README.md).
    """

    system: SystemName
    seed: int = 0
    tau: float = 1.0
    double_q: bool = False
    updates: int = 10_000
    batch_size: int = 64
    learning_rate: float = 1e-3
    hidden: tuple[int, ...] = ()
    dt: float = 0.05
    buffer_size: int = 100_000
    activation: Literal["relu", "tanh"] = "relu"
    gamma_start: float = 0.9
    gamma_halving_every: int = 1_000
    gamma_max: float = 0.985
    eval_every: int = 500
    target_update_every: int = 1
    average_rate: float = 0.002
    grad_clip_norm: float = 0.0
    weight_decay: float = 0.0
    layer_norm: bool = False
    residual_gradient: bool = False
    bounded_by_margin: bool | None = None

    def __post_init__(self) -> None:
        if self.system not in SYSTEM_NAMES:
            raise ValueError(f"RunConfig.system: expected one of {SYSTEM_NAMES}, got {self.system!r}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"RunConfig.tau must lie in (0, 1], got {self.tau}")
        if not 0.0 < self.gamma_start <= self.gamma_max < 1.0:
            raise ValueError("RunConfig: expected 0 < gamma_start <= gamma_max < 1")
        if not 0.0 <= self.average_rate <= 1.0:
            raise ValueError(f"RunConfig.average_rate must lie in [0, 1], got {self.average_rate}")
        if self.residual_gradient and self.tau < 1.0:
            raise ValueError("RunConfig.residual_gradient bootstraps on the online network: needs tau = 1")
        if self.grad_clip_norm < 0 or self.weight_decay < 0:
            raise ValueError("RunConfig: grad_clip_norm and weight_decay must be non-negative")
        for name in (
            "updates",
            "batch_size",
            "buffer_size",
            "gamma_halving_every",
            "eval_every",
            "target_update_every",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"RunConfig.{name} must be at least 1, got {getattr(self, name)}")
        if not (self.learning_rate > 0 and self.dt > 0):
            raise ValueError("RunConfig: learning_rate and dt must be positive")
        if not self.hidden:
            object.__setattr__(self, "hidden", SYSTEMS[self.system].hidden)
        if self.bounded_by_margin is None:
            object.__setattr__(self, "bounded_by_margin", SYSTEMS[self.system].bounded_by_margin)
        if any(int(w) < 1 for w in self.hidden):
            raise ValueError(f"RunConfig.hidden: widths must be positive, got {self.hidden}")
        object.__setattr__(self, "hidden", tuple(int(w) for w in self.hidden))

    @property
    def label(self) -> str:
        """The configuration without the seed, as it appears in tables and legends."""
        return f"tau={self.tau:g}, {'clipped double-Q' if self.double_q else 'vanilla'}"

    @property
    def run_id(self) -> str:
        kind = "clipped" if self.double_q else "vanilla"
        return f"{self.system}_tau{self.tau:g}_{kind}_seed{self.seed}"

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        return cls(**{**FIELDS_ADDED_LATER, **d, "hidden": tuple(d.get("hidden", ()))})


def discount(update: int, cfg: RunConfig) -> float:
    """The discount at an update: 1 - gamma halves every ``gamma_halving_every`` updates."""
    one_minus = (1.0 - cfg.gamma_start) * 0.5 ** (update // cfg.gamma_halving_every)
    return min(1.0 - one_minus, cfg.gamma_max)


# ---------------------------------------------------------------------------------------------
# 2. The two systems: state box, discrete controls, l(x), exact one-step transitions
# ---------------------------------------------------------------------------------------------


def _double_integrator_margin(states: np.ndarray) -> np.ndarray:
    """l(x) = 1 - |x|: positive on the allowed interval x in [-1, 1]."""
    return 1.0 - np.abs(states[:, 0])


def _double_integrator_step(states: np.ndarray, controls: np.ndarray, dt: float) -> np.ndarray:
    """Exact flow of x' = v, v' = a over dt with the acceleration held."""
    x, v, a = states[:, 0], states[:, 1], controls
    return np.stack([x + v * dt + 0.5 * a * dt**2, v + a * dt], axis=1)


def _dubins_margin(states: np.ndarray) -> np.ndarray:
    """l(x) = |(x, y)| - 1: negative inside the unit disk, the failure set."""
    return np.hypot(states[:, 0], states[:, 1]) - 1.0


def _dubins_step(states: np.ndarray, controls: np.ndarray, dt: float) -> np.ndarray:
    """Exact flow of the unit-speed Dubins car over dt: a circular arc of radius 1/|u|, or a
    straight line when u = 0. The heading is wrapped to [-pi, pi)."""
    x, y, th, u = states[:, 0], states[:, 1], states[:, 2], controls
    th_next = th + u * dt
    turning = np.abs(u) > 1e-12
    safe_u = np.where(turning, u, 1.0)
    x_arc = x + (np.sin(th_next) - np.sin(th)) / safe_u
    y_arc = y - (np.cos(th_next) - np.cos(th)) / safe_u
    x_next = np.where(turning, x_arc, x + dt * np.cos(th))
    y_next = np.where(turning, y_arc, y + dt * np.sin(th))
    return np.stack([x_next, y_next, wrap_angle(th_next)], axis=1)


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi)."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


@dataclasses.dataclass(frozen=True)
class System:
    """A benchmark: its state box, discrete controls, l(x), transitions and ground truth.

    Attributes:
        name: the system's key in :data:`SYSTEMS`.
        dynamics: hjspar's model (the solver's ground truth and the tests' RK4 reference).
        lo, hi: the state box the behaviour policy and the evaluation sample uniformly.
        periodic_dims: angle axes (fed to the network as cos and sin).
        controls: the discrete control set of the Q network (the model's single control).
        hidden: the paper's hidden layer widths.
        bounded_by_margin: the default Q head (RunConfig.bounded_by_margin).
        ground_truth_shape: the level-set grid of the ground truth.
        ground_truth_accuracy: the solver preset of the ground truth (see the systems below).
        margin: l(x) for (N, d) states.
        step: the exact transition x' for (N, d) states, (N,) controls and dt.
    """

    name: SystemName
    dynamics: hjspar.dynamics.Dynamics
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    periodic_dims: tuple[int, ...]
    controls: tuple[float, ...]
    hidden: tuple[int, ...]
    bounded_by_margin: bool
    ground_truth_shape: tuple[int, ...]
    ground_truth_accuracy: Accuracy
    margin: Callable[[np.ndarray], np.ndarray]
    step: Callable[[np.ndarray, np.ndarray, float], np.ndarray]

    @property
    def state_dim(self) -> int:
        return len(self.lo)

    @property
    def feature_dim(self) -> int:
        return self.state_dim + len(self.periodic_dims)

    def sample_states(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Uniform states in the box."""
        return rng.uniform(self.lo, self.hi, size=(n, self.state_dim))

    def features(self, states: np.ndarray) -> np.ndarray:
        """Network input: the box scaled to [-1, 1] per axis, angles as (cos, sin)."""
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        scaled = 2.0 * (states - lo) / (hi - lo) - 1.0
        columns = [scaled[:, k] for k in range(self.state_dim) if k not in self.periodic_dims]
        for k in self.periodic_dims:
            columns += [np.cos(states[:, k]), np.sin(states[:, k])]
        return np.stack(columns, axis=1).astype(np.float32)

    def grid(self, shape: Sequence[int] | None = None) -> hjspar.Grid:
        return hjspar.Grid(self.lo, self.hi, shape or self.ground_truth_shape, self.periodic_dims)


SYSTEMS: dict[SystemName, System] = {
    "double_integrator": System(
        name="double_integrator",
        dynamics=hjspar.dynamics.DoubleIntegrator(max_accel=1.0),
        lo=(-1.5, -2.0),
        hi=(1.5, 2.0),
        periodic_dims=(),
        controls=(-1.0, 1.0),
        hidden=(16, 16),
        bounded_by_margin=False,  # 10 seeds: 95.6 / 82.0 % bounded against 97.35 / 83.7 plain
        ground_truth_shape=(201, 201),
        ground_truth_accuracy="very_high",
        margin=_double_integrator_margin,
        step=_double_integrator_step,
    ),
    "dubins": System(
        name="dubins",
        dynamics=hjspar.dynamics.DubinsCar(speed=1.0, max_turn_rate=1.0),
        lo=(-3.0, -3.0, -math.pi),
        hi=(3.0, 3.0, math.pi),
        periodic_dims=(2,),
        controls=(-1.0, 0.0, 1.0),
        hidden=(32, 32, 32),
        bounded_by_margin=True,  # 5 seeds: 99.4 / 83.9 % bounded against 98.1 / 72.1 plain
        ground_truth_shape=(101, 101, 101),
        # WENO5 keeps a small limit cycle inside the disk near the cone tip of l at the origin
        # (max |dV|/dt ~ 5e-3 at any horizon), so it never meets the convergence test; WENO3
        # converges and agrees with WENO5 at t = 8 s on 99.997 % of the signs (51^3 grid).
        ground_truth_accuracy="high",
        margin=_dubins_margin,
        step=_dubins_step,
    ),
}


# ---------------------------------------------------------------------------------------------
# 3. Ground truth (hjspar's level-set solver) and the two fixed evaluation sets
# ---------------------------------------------------------------------------------------------


def solve_ground_truth(system: System, shape: Sequence[int] | None = None) -> hjspar.Value:
    """The converged safety value on the system's grid; raises if the solve did not converge."""
    grid = system.grid(shape)
    margin = system.margin(grid.states().reshape(-1, grid.ndim)).reshape(grid.shape)
    settings = hjspar.SolverSettings.with_accuracy(system.ground_truth_accuracy)
    value = hjspar.solve(settings, system.dynamics, grid, margin, horizon=None)
    if value.info is None or value.info.stop_reason != "converged":
        raise RuntimeError(f"{system.name}: the ground-truth solve did not converge ({value.info})")
    return value


def load_or_solve_ground_truth(
    system: System, cache_dir: Path, shape: Sequence[int] | None = None
) -> hjspar.Value:
    """The ground truth from ``cache_dir`` when a file for the same grid is there, else solved
    (and stored there)."""
    grid = system.grid(shape)
    path = cache_dir / f"{system.name}_{'x'.join(map(str, grid.shape))}.npz"
    if path.exists():
        value = hjspar.load_value(path)
        if value.grid == grid and value.info is not None and value.info.converged:
            return value
    value = solve_ground_truth(system, grid.shape)
    value.save(path)
    return value


@dataclasses.dataclass(frozen=True)
class EvaluationSet:
    """States and their ground-truth safety (V >= 0)."""

    name: str
    states: np.ndarray
    safe: np.ndarray


def make_evaluation_sets(
    system: System,
    value: hjspar.Value,
    n_uniform: int = 10_000,
    n_band: int = 2_000,
    band: float = 0.1,
    seed: int = 12_345,
) -> tuple[EvaluationSet, EvaluationSet]:
    """Two fixed sets, the same for every run: uniform states in the box, and uniform states
    restricted to the band |V_true| < ``band`` around the zero level set (the hard part)."""
    rng = np.random.default_rng(seed)
    uniform = system.sample_states(rng, n_uniform)
    v_uniform = value.interpolate(uniform)
    band_states: list[np.ndarray] = []
    found = 0
    for _ in range(1_000):
        candidates = system.sample_states(rng, 20 * n_band)
        v = value.interpolate(candidates)
        keep = candidates[np.abs(v) < band]  # NaN (outside the grid) compares False
        band_states.append(keep)
        found += len(keep)
        if found >= n_band:
            break
    else:
        raise RuntimeError(f"{system.name}: could not find {n_band} states with |V| < {band}")
    in_band = np.concatenate(band_states)[:n_band]
    if np.isnan(v_uniform).any():
        raise RuntimeError(f"{system.name}: the ground truth does not cover the state box")
    return (
        EvaluationSet("uniform", uniform, v_uniform >= 0.0),
        EvaluationSet("band", in_band, value.interpolate(in_band) >= 0.0),
    )


# ---------------------------------------------------------------------------------------------
# 4. The Q network, the safety Bellman target (Eq. 6) and target networks
# ---------------------------------------------------------------------------------------------


class QEnsemble(nn.Module):
    """``members`` independent MLPs from state features to one Q value per discrete control,
    each layer of all members computed in one batched matmul (clipped double-Q costs about what
    one network does). Layers are initialised as ``nn.Linear`` does.

    ``forward`` maps (B, in_dim) features to (members, B, n_controls) Q values; with
    ``bounded_by_margin`` it takes l(x) too and returns l(x) - softplus(MLP(x)), never above l(x).
    """

    def __init__(
        self,
        members: int,
        in_dim: int,
        hidden: Sequence[int],
        n_controls: int,
        activation: Literal["relu", "tanh"] = "relu",
        layer_norm: bool = False,
        bounded_by_margin: bool = False,
    ) -> None:
        super().__init__()
        self.layer_norm = layer_norm
        self.bounded_by_margin = bounded_by_margin
        self.activation = torch.tanh if activation == "tanh" else torch.relu
        sizes = [in_dim, *hidden, n_controls]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        self.norm_gains = nn.ParameterList()
        self.norm_biases = nn.ParameterList()
        for width in hidden if layer_norm else ():
            self.norm_gains.append(nn.Parameter(torch.ones(members, 1, width)))
            self.norm_biases.append(nn.Parameter(torch.zeros(members, 1, width)))
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(members, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(members, 1, fan_out).uniform_(-bound, bound)))

    @property
    def members(self) -> int:
        return self.weights[0].shape[0]

    def forward(self, features: torch.Tensor, margin: torch.Tensor | None = None) -> torch.Tensor:
        h = self._mlp(features)
        if not self.bounded_by_margin:
            return h
        if margin is None:
            raise ValueError("QEnsemble: a head bounded by the margin needs l(x) (margin=...)")
        return margin[None, :, None] - nn.functional.softplus(h)

    def _mlp(self, features: torch.Tensor) -> torch.Tensor:
        h = features.expand(self.members, *features.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                if self.layer_norm:
                    h = nn.functional.layer_norm(h, h.shape[-1:])
                    h = torch.addcmul(self.norm_biases[i], h, self.norm_gains[i])
                h = self.activation(h)
        return h


def safety_bellman_target(margin: torch.Tensor, next_value: torch.Tensor, gamma: float) -> torch.Tensor:
    """Eq. 6: (1 - gamma) l(x) + gamma min{l(x), V(x')}, with l measured at the current state.

    It equals l(x) wherever l(x) <= V(x') and is never above l(x): a state is at most as safe as
    the margin it has now.
    """
    return (1.0 - gamma) * margin + gamma * torch.minimum(margin, next_value)


def state_value(q: QEnsemble, features: torch.Tensor, margin: torch.Tensor | None = None) -> torch.Tensor:
    """V(x) = max_u Q(x, u); with two members (clipped double-Q) Q is their minimum. ``margin``:
    l(x), which a head bounded by the margin needs."""
    return q(features, margin).min(dim=0).values.max(dim=1).values


@torch.no_grad()
def soft_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """Q' <- tau Q + (1 - tau) Q'."""
    for p_target, p_online in zip(target.parameters(), online.parameters(), strict=True):
        p_target.lerp_(p_online, tau)


# ---------------------------------------------------------------------------------------------
# 5. One run: collect transitions, train, evaluate every ``eval_every`` updates
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Transitions:
    """A replay buffer of (x, u, x') with l(x), stored as network features."""

    features: torch.Tensor  # (N, feature_dim) of x
    control_index: torch.Tensor  # (N,) index into System.controls
    margin: torch.Tensor  # (N,) l(x), measured before the step
    next_features: torch.Tensor  # (N, feature_dim) of x'
    next_margin: torch.Tensor  # (N,) l(x'): what a head bounded by the margin needs at x'


def collect_transitions(system: System, cfg: RunConfig, rng: np.random.Generator) -> Transitions:
    """The behaviour policy ignores the critic: uniform states in the box, uniform controls."""
    states = system.sample_states(rng, cfg.buffer_size)
    index = rng.integers(len(system.controls), size=cfg.buffer_size)
    next_states = system.step(states, np.asarray(system.controls)[index], cfg.dt)
    return Transitions(
        features=torch.from_numpy(system.features(states)),
        control_index=torch.from_numpy(index),
        margin=torch.from_numpy(system.margin(states).astype(np.float32)),
        next_features=torch.from_numpy(system.features(next_states)),
        next_margin=torch.from_numpy(system.margin(next_states).astype(np.float32)),
    )


@torch.no_grad()
def accuracy(system: System, q: QEnsemble, evaluation: EvaluationSet) -> float:
    """Fraction of states whose learned sign (V >= 0: safe) matches the ground truth."""
    margin = torch.from_numpy(system.margin(evaluation.states).astype(np.float32))
    v = state_value(q, torch.from_numpy(system.features(evaluation.states)), margin)
    return float(np.mean((v.numpy() >= 0.0) == evaluation.safe))


@dataclasses.dataclass
class RunResult:
    """A finished run: its config and one row per evaluation."""

    config: RunConfig
    updates: list[int]
    gammas: list[float]
    uniform_accuracy: list[float]
    band_accuracy: list[float]
    losses: list[float]  # mean TD loss since the previous evaluation (NaN before training)
    wall_s: float

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["config"] = self.config.to_dict()
        d["losses"] = [None if math.isnan(x) else x for x in self.losses]
        return {"format": "hjspar.appendix_a.run", "version": RUN_FORMAT_VERSION, **d}

    @classmethod
    def from_dict(cls, d: dict) -> RunResult:
        if d.get("format") != "hjspar.appendix_a.run" or d.get("version") != RUN_FORMAT_VERSION:
            raise ValueError("not an hjspar appendix-A run file of a supported version")
        return cls(
            config=RunConfig.from_dict(d["config"]),
            updates=list(d["updates"]),
            gammas=list(d["gammas"]),
            uniform_accuracy=list(d["uniform_accuracy"]),
            band_accuracy=list(d["band_accuracy"]),
            losses=[math.nan if x is None else x for x in d["losses"]],
            wall_s=float(d["wall_s"]),
        )


def train(cfg: RunConfig, evaluation: tuple[EvaluationSet, EvaluationSet]) -> RunResult:
    """Trains one Q network (two for clipped double-Q) and evaluates it on both sets.

    The loss is the mean squared TD error against the Eq. 6 target, summed over the members;
    both members of clipped double-Q regress on the same target (the minimum of the two target
    networks, as in TD3). The accuracies are those of the Polyak average of the online weights
    (``cfg.average_rate``), or of the online network itself when the rate is 0.
    """
    start = time.perf_counter()
    system = SYSTEMS[cfg.system]
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    buffer = collect_transitions(system, cfg, rng)
    generator = torch.Generator().manual_seed(cfg.seed)

    members = 2 if cfg.double_q else 1
    n_controls = len(system.controls)
    online = QEnsemble(
        members,
        system.feature_dim,
        cfg.hidden,
        n_controls,
        cfg.activation,
        cfg.layer_norm,
        bool(cfg.bounded_by_margin),
    )
    target = copy.deepcopy(online).requires_grad_(False)
    evaluated = copy.deepcopy(online).requires_grad_(False) if cfg.average_rate > 0 else online
    optimiser = torch.optim.Adam(
        online.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay, fused=True
    )
    batches = torch.randint(len(buffer.margin), (cfg.updates, cfg.batch_size), generator=generator)

    result = RunResult(cfg, [], [], [], [], [], 0.0)
    uniform_set, band_set = evaluation

    def record(update: int, loss: float) -> None:
        result.updates.append(update)
        result.gammas.append(discount(update, cfg))
        result.uniform_accuracy.append(accuracy(system, evaluated, uniform_set))
        result.band_accuracy.append(accuracy(system, evaluated, band_set))
        result.losses.append(loss)

    record(0, math.nan)
    loss_sum = torch.zeros(())
    for update in range(1, cfg.updates + 1):
        gamma = discount(update - 1, cfg)
        idx = batches[update - 1]
        with torch.set_grad_enabled(cfg.residual_gradient):
            bootstrap = online if cfg.residual_gradient else target
            next_value = state_value(bootstrap, buffer.next_features[idx], buffer.next_margin[idx])
            y = safety_bellman_target(buffer.margin[idx], next_value, gamma)
        u = buffer.control_index[idx].expand(online.members, -1).unsqueeze(-1)
        q_taken = (
            online(buffer.features[idx], buffer.margin[idx]).gather(2, u).squeeze(-1)
        )  # (members, batch)
        loss = (q_taken - y).square().mean(dim=1).sum()
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip_norm > 0:
            nn.utils.clip_grad_norm_(online.parameters(), cfg.grad_clip_norm)
        optimiser.step()
        if update % cfg.target_update_every == 0:
            soft_update(target, online, cfg.tau)
        if evaluated is not online:
            soft_update(evaluated, online, cfg.average_rate)
        loss_sum += loss.detach()
        if update % cfg.eval_every == 0 or update == cfg.updates:
            record(update, float(loss_sum) / (update - result.updates[-1]))
            loss_sum.zero_()
    result.wall_s = time.perf_counter() - start
    return result


# ---------------------------------------------------------------------------------------------
# 6. The study: every (system, tau, double-Q, seed), resumable, on a process pool
# ---------------------------------------------------------------------------------------------


def study_configs(
    systems: Iterable[SystemName] = SYSTEM_NAMES,
    taus: Iterable[float] = (1.0, 0.1, 0.01),
    seeds: Iterable[int] = range(5),
    updates: int = 10_000,
    double_q: Iterable[bool] = (False, True),
    **overrides: object,
) -> list[RunConfig]:
    """The issue's grid: tau x {vanilla, clipped double-Q} x seeds per system; ``overrides``
    sets further :class:`RunConfig` fields on every run."""
    taus, seeds, double_q = tuple(taus), tuple(seeds), tuple(double_q)
    return [
        RunConfig(system=s, seed=seed, tau=tau, double_q=dq, updates=updates, **overrides)  # type: ignore[arg-type]
        for s in systems
        for tau in taus
        for dq in double_q
        for seed in seeds
    ]


def run_path(runs_dir: Path, cfg: RunConfig) -> Path:
    return runs_dir / f"{cfg.run_id}.json"


def load_finished_run(runs_dir: Path, cfg: RunConfig) -> RunResult | None:
    """A stored run with exactly this config, or None (absent, unreadable or stale: then it is
    run again and its file replaced)."""
    stored = runner.read_marker(run_path(runs_dir, cfg))
    try:
        result = RunResult.from_dict(stored)
    except (ValueError, KeyError, TypeError, AttributeError):
        return None
    return result if result.config == cfg else None


def save_run(runs_dir: Path, result: RunResult) -> Path:
    path = run_path(runs_dir, result.config)
    runner.write_marker(path, result.to_dict())
    return path


def _init_worker() -> None:
    # Tiny networks: one thread per process beats contention between the pool's processes.
    torch.set_num_threads(1)


def run_study(
    configs: Sequence[RunConfig],
    evaluation: dict[SystemName, tuple[EvaluationSet, EvaluationSet]],
    runs_dir: Path,
    workers: int = 2,
    on_done: Callable[[RunResult, bool], None] | None = None,
) -> list[RunResult]:
    """Runs every config not yet stored under ``runs_dir`` (one JSON per run, written as soon as
    the run ends, so an interrupted study resumes where it stopped) on the experiments' runner,
    and returns all results in the order of ``configs``. ``on_done(result, reused)`` reports
    progress."""
    by_id = {cfg.run_id: cfg for cfg in configs}

    def save(job: runner.Job, result: RunResult) -> RunResult:
        save_run(runs_dir, result)
        return result

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # in this process too: tiny networks, one thread is fastest
    try:
        results = runner.run_jobs(
            train,
            [runner.Job(cfg.run_id, (cfg, evaluation[cfg.system])) for cfg in configs],
            load=lambda job: load_finished_run(runs_dir, by_id[job.id]),
            save=save,
            on_done=None if on_done is None else lambda job, result, reused: on_done(result, reused),
            workers=workers,
            initializer=_init_worker,
        )
    finally:
        torch.set_num_threads(threads)
    return [results[cfg.run_id] for cfg in configs]
