"""SPAR (the paper's Algorithm 1, as its authors' release ran it): a performance SAC and a safety
actor-critic side by side.

Acting (``decide``). The safety policy pi_S intervenes, least-restrictively, when the learned
value of the state is below the margin, Q_S(x, pi_S(x)) <= eps (Eq. 5, the release; Algorithm 1's
test of the performance action, Q_S(x, u) < eps, is ``intervention_test="performance_action"``).

Learning (``update``), on one replay minibatch:

1. the performance SAC's twin critics (soft Bellman error) and the safety critic, regressed onto
   the discounted safety Bellman target (Fisac et al. 2019; Eq. 6)

       y = (1 - gamma) l(x) + gamma min(l(x), Q'_S(x', u')),    u' ~ pi_S(x')

   with l(x) the signed distance to the track edge before the step, Q'_S the slow target
   critic, y = l(x) where the episode ended (success, stuck), and at a crash the failed state's
   value ``failure_value`` in place of Q'_S (the car's centre is still 0.5-1.5 m inside the edge
   when its footprint leaves the track, so l(x') would read as a near miss);
2. both actors: SAC's, and pi_S, a squashed Gaussian maximising Q_S with the fixed entropy
   weight ``safety_alpha``: minimise alpha_S log pi_S(u | x) - A_S(x, u), u ~ pi_S(x) (R(x, u)
   for the residual critic: V_S(x) and l(x) do not depend on u);
3. the targets (Polyak; the safety critic's with the faster ``safety_tau``).

The safety critic (``safety_q``) is one network, no twin (Appendix A found clipped double-Q of
no help), of one of two forms:

- ``safety_critic="dueling"`` (the release): Q_S(x, u) = V_S(x) + A_S(x, u);
- ``safety_critic="residual"`` (the release's later critic, the ``spar_residual`` preset):
  Q_S(x, u) = l(x) + R(x, u), R learned, l(x) the same signed distance to the edge that the
  target reads (the replay row's ``l`` at x and ``l_next`` at x', so Q'_S(x', u') =
  l(x') + R'(x', u'); the env's ``lx`` when acting). Q_S starts at the failure margin, and R
  learns how far the future lowers it.

The target and the tests are the same for both; pi_S maximises the part of Q_S that depends on u
(``safety_objective``: A_S, or R). Each phase's two losses share no parameters, so each phase is
one backward pass over both. The safety discount follows the paper's 250k-step
schedule, gamma_k = 1 - 0.15^(1 + k / 250), k = step // 1000, whatever the run's length.

Departures from the release, each a switch: ``safety_actor="deterministic"`` (Algorithm 1's
deterministic policy gradient with a target actor), ``gamma_schedule="run_length"`` (the schedule
compressed into the run), ``failure_value=None`` (y = l(x) at a crash too).

hjspar's variants, each consulting the static HJ value V_HJ of the true state (as SafeSAC's
shield does):

- ``hj_fallback``: where the learned value lets the performance action pass but V_HJ is below
  ``hj_margin`` (the learned value is the more optimistic of the two), the HJ shield's safe
  control is applied instead. The learned value keeps every other decision, so SPAR stays free
  to intervene where the nominal value is too optimistic for the car it drives, and the static
  value bounds how far the learning can unlearn it.
- ``hj_handover_steps``: until that training step the HJ shield makes every safety decision
  (V_HJ < ``hj_margin``, its safe control); its interventions are stored and train Q_S and pi_S,
  so that pi_S has learned from rescues on the real car before it acts. From then on SPAR's own
  test and pi_S decide.
- ``rescue_batch`` (with the handover, the ``spar_hj_rescues`` preset): pi_S trained on the
  rescues before it acts. pi_S's loss also averages over states drawn from the transitions a
  safety action was applied in (until the handover, the HJ shield's rescues), so that it learns
  the states it will act in instead of the uniform minibatch's, where few need a rescue.
- ``safety_action_rule="critic_argmax"``: the safety action is the learned critic's own best
  action, u_S(x) = argmax_u Q_S(x, u) over a grid of the action square, for the test
  (Q_S(x, u_S(x)) <= eps) and the rescue; pi_S still trains and still gives the target's u'.
  With the release's fixed entropy weight pi_S ends near exp(A_S / alpha_S), close to uniform
  where A_S spans less than alpha_S, and its mean is then the square's centre whatever the state
  (``hjspar-experiment safety-policy``); a 2-d action is small enough to search.
- ``target_rule="max"``: the target's next value is Eq. 6's and Algorithm 1's
  max_u' Q'_S(x', u'), over a ``target_grid_points`` x ``target_grid_points`` grid of the action
  square, instead of Q'_S(x', u') at u' ~ pi_S(x') (the release). With a near-uniform pi_S the
  release's target values a near-random safety policy: its V_S falls below V_HJ as the discount's
  horizon grows (``critic_gap.csv`` of every 250k run), and a state the optimal rescue saves
  reads as unsafe. The max makes V_S the learned critic's optimal safety value, as the paper's
  Appendix A (vanilla DQN) learns it. With ``safety_action_rule="critic_argmax"`` the test, the
  rescue and the target all read the critic's own best action.
- ``hj_shield``: SPAR inside the static shield: wherever V_HJ < ``hj_margin`` the HJ safe control,
  whatever SPAR's test says; elsewhere SPAR's test and pi_S. The fallback leaves pi_S's own
  rescues to pi_S, and a pi_S still learning rescues badly: the shield keeps the static value's
  guarantee whole, while SPAR may still intervene where V_HJ calls the state safe.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch
from torch import nn

from hjspar._atomic import atomic_write
from hjspar._torch_files import load_weights
from hjspar.agents.base import Decision
from hjspar.agents.sac import SAC, SACConfig, optimizer_step
from hjspar.nn.features import FeatureExtractor
from hjspar.nn.flat import FlatAdam, FlatParameters, flat_copy, polyak_update
from hjspar.nn.networks import DeterministicActor, DuelingQNetwork, ResidualQNetwork, SquashedGaussianActor

if TYPE_CHECKING:
    from hjspar.track_value import TrackValue
    from hjspar.training.replay import Batch

CRITIC_FORMAT = "hjspar.safety_critic"
CRITIC_VERSION = 2  # 2: the dueling critic, and the kind of the safety actor
SafetyActorKind = Literal["squashed_gaussian", "deterministic"]
SafetyCriticKind = Literal["dueling", "residual"]
SafetyCritic = DuelingQNetwork | ResidualQNetwork
CRITIC_CLASSES: dict[str, type[SafetyCritic]] = {"dueling": DuelingQNetwork, "residual": ResidualQNetwork}
ACTOR_CLASSES: dict[str, type[nn.Module]] = {
    "squashed_gaussian": SquashedGaussianActor,
    "deterministic": DeterministicActor,
}

__all__ = [
    "SPAR",
    "SPARConfig",
    "action_grid",
    "load_safety_critic",
    "safety_bellman_target",
    "safety_gamma",
    "safety_q",
    "save_safety_critic",
]


def safety_gamma(step: int, schedule_steps: int = 250_000, base: float = 0.15, interval: int = 1000) -> float:
    """SPAR's annealed safety discount gamma_k = 1 - base^(1 + k / K), k = step // interval,
    K = schedule_steps // interval, held after K (0.85 rising to 0.9775 with base 0.15)."""
    k_max = max(1, schedule_steps // interval)
    k = min(step // interval, k_max)
    return 1.0 - base ** (1.0 + k / k_max)


def safety_bellman_target(
    l: torch.Tensor,
    next_value: torch.Tensor,
    done: torch.Tensor,
    gamma: float,
    failure: torch.Tensor | None = None,
    failure_value: float | None = None,
) -> torch.Tensor:
    """y = (1 - gamma) l + gamma min(l, V'(x')); y = l where ``done``; where ``failure`` (a crash)
    and ``failure_value`` is given, V'(x') is ``failure_value``. Never above l."""
    bootstrapped = (1.0 - gamma) * l + gamma * torch.minimum(l, next_value)
    y = torch.where(done > 0.5, l, bootstrapped)
    if failure is None or failure_value is None:
        return y
    crashed = (1.0 - gamma) * l + gamma * torch.clamp(l, max=failure_value)
    return torch.where(failure > 0.5, crashed, y)


@dataclasses.dataclass
class SPARConfig:
    """SPAR's hyperparameters (defaults: the paper and its release, shared/L2R_TASK.md).

    Attributes:
        sac: the performance learner's SAC settings (its anti-stall rule also floors pi_S's action).
        margin: eps, in metres of the safety value.
        safety_lr: Adam learning rate of the safety actor and critic.
        safety_tau: Polyak step of the safety critic's target (and of pi_S's, when deterministic).
        safety_alpha: fixed entropy weight in the squashed-Gaussian safety actor's loss.
        safety_actor: ``"squashed_gaussian"`` (the release: u' ~ pi_S(x') in the target) or
            ``"deterministic"`` (Algorithm 1: DPG, u' = pi'_S(x') from a target actor).
        safety_critic: ``"dueling"``, Q_S = V_S(x) + A_S(x, u) (the release), or
            ``"residual"``, Q_S = l(x) + R(x, u) (the release's later critic; its warm start
            needs a file of ``hjspar-pretrain critic --safety-critic residual``).
        intervention_test: ``"safety_action"``, Q_S(x, pi_S(x)) <= eps (the release), or
            ``"performance_action"``, Q_S(x, u) < eps (Algorithm 1 as printed).
        gamma_schedule: ``"paper"`` (the 250k-step schedule whatever the run length),
            ``"run_length"`` (the same rise compressed into ``TrainConfig.steps``) or ``"fixed"``.
        gamma_base, gamma_interval, gamma_schedule_steps: the schedule's base (0.15), step
            (1,000 env steps) and length (250,000 env steps).
        fixed_gamma: the safety discount with ``gamma_schedule="fixed"``.
        failure_value: the value of a crashed (violating) next state in the safety target
            (0: the edge of the failure set); None: y = l(x) at a crash, as at any episode end.
        pretrained_actor: warm-start pi_S too when the pretrained file has a safety actor of
            the configured kind (hjspar's addition; the release pretrains only the critic).
        sample_safety_action: an intervention in training applies a sample of pi_S (SAC-style
            exploration) instead of its mean action (Algorithm 1's u = pi_S(x); the default: a
            rescue should not be a random draw, and the mean is what the test scored).
        safety_action_rule: ``"policy"``, the safety action is pi_S's (the release), or
            ``"critic_argmax"`` (hjspar's variant, module docstring): the action of an
            ``action_grid_points`` x ``action_grid_points`` grid of the action square that
            maximises A_S (R), u_S(x) = argmax_u Q_S(x, u), for the test and the rescue alike.
        action_grid_points: the grid's points per action dimension (``"critic_argmax"``).
        target_rule: ``"policy"``, the target's next value is Q'_S(x', u') at u' from pi_S
            (the release), or ``"max"``, max_u' Q'_S(x', u') over a grid (Eq. 6, Algorithm 1;
            hjspar's variant, module docstring).
        target_grid_points: that grid's points per action dimension (``"max"``); 3 gives the
            bang-bang controls and the square's centre and costs 256 x 9 critic rows an update.
        hj_fallback: hjspar's variant (module docstring): the HJ safe control where V_S lets the
            action pass but the static value V_HJ of the true state is below ``hj_margin``.
            Needs the track's value file (``TrainConfig.value``).
        hj_handover_steps: hjspar's variant (module docstring): the HJ shield decides until
            this training step, then SPAR's own test and pi_S (0: from the start).
        hj_shield: hjspar's variant (module docstring): the HJ safe control wherever V_HJ of the
            true state is below ``hj_margin``, before SPAR's own test.
        hj_margin: eps of the variants' test on V_HJ, in metres; None: ``margin``.
        rescue_batch: hjspar's variant (module docstring): pi_S's loss also averages over this
            many states where a safety action was applied, drawn from the replay's intervened
            rows (the trainer's ``ReplayBuffer.sample(rescue_states=...)``); 0: the minibatch only.
    """

    sac: SACConfig = dataclasses.field(default_factory=SACConfig)
    margin: float = 3.0
    safety_lr: float = 3e-3
    safety_tau: float = 0.05
    safety_alpha: float = 0.2
    safety_actor: SafetyActorKind = "squashed_gaussian"
    safety_critic: SafetyCriticKind = "dueling"
    intervention_test: Literal["safety_action", "performance_action"] = "safety_action"
    gamma_schedule: Literal["paper", "run_length", "fixed"] = "paper"
    gamma_base: float = 0.15
    gamma_interval: int = 1000
    gamma_schedule_steps: int = 250_000
    fixed_gamma: float = 0.9775
    failure_value: float | None = 0.0
    pretrained_actor: bool = True
    sample_safety_action: bool = False
    safety_action_rule: Literal["policy", "critic_argmax"] = "policy"
    action_grid_points: int = 9
    target_rule: Literal["policy", "max"] = "policy"
    target_grid_points: int = 3
    hj_fallback: bool = False
    hj_handover_steps: int = 0
    hj_shield: bool = False
    hj_margin: float | None = None
    rescue_batch: int = 0

    @property
    def uses_hj_value(self) -> bool:
        """Whether a variant consults the static HJ value at the true state."""
        return self.hj_fallback or self.hj_shield or self.hj_handover_steps > 0

    @property
    def hj_threshold(self) -> float:
        """eps of the variants' test on V_HJ."""
        return self.margin if self.hj_margin is None else self.hj_margin

    def __post_init__(self) -> None:
        if isinstance(self.sac, Mapping):
            self.sac = SACConfig(**self.sac)
        _expect_one_of("safety_actor", self.safety_actor, tuple(ACTOR_CLASSES))
        _expect_one_of("safety_critic", self.safety_critic, tuple(CRITIC_CLASSES))
        _expect_one_of("intervention_test", self.intervention_test, ("safety_action", "performance_action"))
        _expect_one_of("gamma_schedule", self.gamma_schedule, ("paper", "run_length", "fixed"))
        _expect_one_of("safety_action_rule", self.safety_action_rule, ("policy", "critic_argmax"))
        _expect_one_of("target_rule", self.target_rule, ("policy", "max"))
        for name in ("action_grid_points", "target_grid_points"):
            if getattr(self, name) < 2:
                raise ValueError(f"{name}: expected >= 2 per dimension, got {getattr(self, name)}")
        if not 0 < self.safety_tau <= 1:
            raise ValueError(f"safety_tau: expected in (0, 1], got {self.safety_tau}")
        if not self.safety_lr > 0 or not self.safety_alpha >= 0:
            raise ValueError("safety_lr (> 0) and safety_alpha (>= 0) must be valid")
        if not np.isfinite(self.margin):
            raise ValueError(f"margin: expected a finite safety value in metres, got {self.margin}")
        if self.hj_handover_steps < 0:
            raise ValueError(f"hj_handover_steps: expected >= 0, got {self.hj_handover_steps}")
        if self.rescue_batch < 0:
            raise ValueError(f"rescue_batch: expected >= 0 states, got {self.rescue_batch}")
        if self.hj_margin is not None and not np.isfinite(self.hj_margin):
            raise ValueError(
                f"hj_margin: expected a finite safety value in metres or None, got {self.hj_margin}"
            )
        if self.failure_value is not None and not np.isfinite(self.failure_value):
            raise ValueError(f"failure_value: expected a finite value or None, got {self.failure_value}")
        if not 0 < self.gamma_base < 1 or not 0 <= self.fixed_gamma < 1:
            raise ValueError("gamma_base and fixed_gamma: expected in (0, 1)")
        if self.gamma_interval < 1 or self.gamma_schedule_steps < 1:
            raise ValueError("gamma_interval and gamma_schedule_steps: expected >= 1")


def action_grid(points: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """(points^2, 2): every [steer, accel] of a ``points`` x ``points`` grid of the action square."""
    axis = torch.linspace(-1.0, 1.0, points, device=device)
    return torch.cartesian_prod(axis, axis)


def _expect_one_of(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name}: expected one of {allowed}, got {value!r}")


def safety_q(
    critic: SafetyCritic, obs: torch.Tensor, action: torch.Tensor, l: torch.Tensor | None
) -> torch.Tensor:
    """Q_S(x, u) of a safety critic; ``l``: l(x) of each row, which only the residual critic reads."""
    if isinstance(critic, ResidualQNetwork):
        if l is None:
            raise ValueError("safety_critic='residual': Q_S = l(x) + R(x, u) needs l(x) (the env's lx)")
        return l + critic(obs, action)  # Q_S(x, u) = l(x) + R(x, u)
    return critic(obs, action)  # Q_S(x, u) = V_S(x) + A_S(x, u)


def save_safety_critic(
    critic: SafetyCritic,
    actor: nn.Module | None,
    path: str | os.PathLike[str],
    info: Mapping[str, Any],
) -> Path:
    """Writes pretrained safety networks (``hjspar-pretrain critic``), atomically."""
    kind = next((k for k, cls in ACTOR_CLASSES.items() if isinstance(actor, cls)), None)
    if actor is not None and kind is None:
        raise TypeError(f"actor: expected one of {sorted(ACTOR_CLASSES)}, got {type(actor).__name__}")
    critic_kind = next((k for k, cls in CRITIC_CLASSES.items() if isinstance(critic, cls)), None)
    if critic_kind is None:
        raise TypeError(f"critic: expected one of {sorted(CRITIC_CLASSES)}, got {type(critic).__name__}")
    payload = {
        "format": CRITIC_FORMAT,
        "version": CRITIC_VERSION,
        "critic_kind": critic_kind,
        "critic": _cpu_state(critic),
        "actor": None if actor is None else _cpu_state(actor),
        "actor_kind": kind,
        "info": dict(info),
    }
    with atomic_write(path) as f:
        torch.save(payload, f)
    return Path(path)


def _cpu_state(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu() for k, v in module.state_dict().items()}


def load_safety_critic(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Reads a file of :func:`save_safety_critic`: ``critic_kind`` (``"dueling"`` in files
    written before the residual critic), ``critic``, ``actor`` (or None), ``actor_kind`` and
    ``info``."""
    payload = load_weights(path, "safety critic file")
    if not isinstance(payload, dict) or payload.get("format") != CRITIC_FORMAT:
        raise ValueError(f"{path}: not an hjspar safety critic file (expected format {CRITIC_FORMAT!r})")
    if payload.get("version") != CRITIC_VERSION:
        raise ValueError(
            f"{path}: safety critic file version {payload.get('version')}, expected {CRITIC_VERSION} "
            "(the dueling critic): pretrain it again with hjspar-pretrain critic"
        )
    payload.setdefault("critic_kind", "dueling")
    if payload["critic_kind"] not in CRITIC_CLASSES:
        raise ValueError(
            f"{path}: unknown safety critic kind {payload['critic_kind']!r}, expected one of "
            f"{sorted(CRITIC_CLASSES)}"
        )
    return payload


class SPAR:
    """Algorithm 1 (a ``Learner``): ``decide`` picks the applied action, ``update`` trains both
    actor-critics. ``total_steps`` is the run's length (for ``gamma_schedule="run_length"``);
    ``hj_value`` the track's static value, which the ``hj_fallback`` and ``hj_handover_steps``
    variants consult."""

    def __init__(
        self,
        config: SPARConfig | None = None,
        features: FeatureExtractor | None = None,
        device: torch.device | str = "cpu",
        total_steps: int = 250_000,
        hj_value: TrackValue | None = None,
    ) -> None:
        self.config = cfg = config or SPARConfig()
        if cfg.uses_hj_value and hj_value is None:
            raise ValueError("SPAR's HJ variants need the track's HJ value file (--value)")
        self.hj_value = hj_value
        self.features = features
        self.device = torch.device(device)
        self.total_steps = total_steps
        self.performance = SAC(cfg.sac, features, self.device)
        self.anti_stall = self.performance.anti_stall
        self.safety_actor = ACTOR_CLASSES[cfg.safety_actor]().to(self.device)
        self.safety_critic: SafetyCritic = CRITIC_CLASSES[cfg.safety_critic]().to(self.device)
        self.safety_actor_flat = FlatParameters(self.safety_actor)
        self.safety_critic_flat = FlatParameters(self.safety_critic)
        self.safety_critic_target, self.safety_critic_target_flat = flat_copy(self.safety_critic)
        self.safety_actor_optimizer = FlatAdam(self.safety_actor_flat, cfg.safety_lr)
        self.safety_critic_optimizer = FlatAdam(self.safety_critic_flat, cfg.safety_lr)
        self.safety_actor_target: nn.Module | None = None  # Algorithm 1's pi'_S, deterministic only
        if cfg.safety_actor == "deterministic":
            self.safety_actor_target, self.safety_actor_target_flat = flat_copy(self.safety_actor)
        self.action_grid = action_grid(cfg.action_grid_points, self.device)
        self.target_grid = action_grid(cfg.target_grid_points, self.device)
        self.intervened = False  # whether the last ``act`` was the safety policy's (evaluation)

    def gamma(self, step: int) -> float:
        cfg = self.config
        if cfg.gamma_schedule == "fixed":
            return cfg.fixed_gamma
        length = cfg.gamma_schedule_steps if cfg.gamma_schedule == "paper" else self.total_steps
        return safety_gamma(step, length, cfg.gamma_base, cfg.gamma_interval)

    def load_pretrained(self, path: str | os.PathLike[str]) -> dict[str, Any]:
        """Warm start: the pretrained critic into online and target (and pi_S, when the file has
        one of the configured kind and ``pretrained_actor``). A critic of the other kind is
        refused: a dueling V_S + A_S does not translate into l + R."""
        payload = load_safety_critic(path)
        kind = self.config.safety_critic
        if payload["critic_kind"] != kind:
            raise ValueError(
                f"{path}: a {payload['critic_kind']} safety critic, but SPAR's is {kind} "
                f"(pretrain one with hjspar-pretrain critic --safety-critic {kind})"
            )
        try:
            self.safety_critic.load_state_dict(payload["critic"])
            self.safety_critic_target.load_state_dict(payload["critic"])
            if self.config.pretrained_actor and payload["actor_kind"] == self.config.safety_actor:
                self.safety_actor.load_state_dict(payload["actor"])
                if self.safety_actor_target is not None:
                    self.safety_actor_target.load_state_dict(payload["actor"])
        except (KeyError, RuntimeError) as err:
            raise ValueError(f"{path}: the safety networks do not fit SPAR's ({err})") from err
        return payload["info"]

    # --- the safety critic ----------------------------------------------------------------------

    def safety_q(
        self, critic: SafetyCritic, obs: torch.Tensor, action: torch.Tensor, l: torch.Tensor | None
    ) -> torch.Tensor:
        """Q_S(x, u) of ``critic`` (the online or the target network): :func:`safety_q`."""
        return safety_q(critic, obs, action, l)

    def safety_objective(
        self, obs: torch.Tensor, action: torch.Tensor, critic: SafetyCritic | None = None
    ) -> torch.Tensor:
        """What pi_S maximises: the part of Q_S(x, u) that depends on u, A_S(x, u) or R(x, u)
        (of the online critic, or of ``critic``)."""
        critic = self.safety_critic if critic is None else critic
        if isinstance(critic, ResidualQNetwork):
            return critic(obs, action)  # R(x, u): l(x) does not depend on u
        return critic.advantage(obs, action)  # A_S(x, u): V_S(x) does not

    # --- acting ---------------------------------------------------------------------------------

    def policy_action(self, x: torch.Tensor, deterministic: bool) -> torch.Tensor:
        """pi_S(x) for a batch of observations: its mean action, or a sample (squashed Gaussian)."""
        if self.config.safety_actor == "deterministic":
            return self.safety_actor(x)
        return self.safety_actor(x, deterministic=deterministic, with_log_prob=False)[0]

    def objective_on_grid(
        self, x: torch.Tensor, grid: torch.Tensor, critic: SafetyCritic | None = None
    ) -> torch.Tensor:
        """(N, G): what pi_S maximises (A_S, or R; of the online critic or ``critic``) at each
        state of ``x`` for each action of ``grid`` (G, 2), in one pass over the N * G pairs."""
        pairs = x.repeat_interleave(len(grid), 0), grid.repeat(len(x), 1)
        return self.safety_objective(*pairs, critic).reshape(len(x), len(grid))

    def max_safety_q(self, critic: SafetyCritic, obs: torch.Tensor, l: torch.Tensor | None) -> torch.Tensor:
        """max_u Q_S(x, u) over ``target_grid``: V_S(x) + max_u A_S(x, u) for the dueling critic,
        l(x) + max_u R(x, u) for the residual one (the rest of Q_S does not depend on u)."""
        best = self.objective_on_grid(obs, self.target_grid, critic).amax(1)
        if isinstance(critic, ResidualQNetwork):
            if l is None:
                raise ValueError("safety_critic='residual': Q_S = l(x) + R(x, u) needs l(x)")
            return l + best
        return critic.value(obs) + best

    def safety_action(self, x: torch.Tensor, deterministic: bool) -> torch.Tensor:
        """The safety action for a batch of observations: pi_S's (``policy_action``), or with
        ``safety_action_rule="critic_argmax"`` the grid action that maximises Q_S(x, u)."""
        if self.config.safety_action_rule == "critic_argmax":
            return self.action_grid[self.objective_on_grid(x, self.action_grid).argmax(1)]
        return self.policy_action(x, deterministic)

    def _l(self, l: float | None) -> torch.Tensor | None:
        """l(x) of one state as the critic's input (the dueling critic does not read it)."""
        if l is None or self.config.safety_critic != "residual":
            return None
        return torch.tensor([l], dtype=torch.float32, device=self.device)

    @torch.no_grad()
    def safety_value(self, obs: np.ndarray, l: float | None = None) -> tuple[float, np.ndarray]:
        """(Q_S(x, u_S(x)), u_S(x)) for one observation vector, u_S the deterministic safety action
        (pi_S's mean, or the grid argmax of ``safety_action_rule="critic_argmax"``): the learned
        V_S and the safe action (``l``: l(x), for the residual critic)."""
        x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(1, -1)
        safe = self.safety_action(x, deterministic=True)
        return float(self.safety_q(self.safety_critic, x, safe, self._l(l))[0]), safe[0].cpu().numpy()

    def hj_safe_control(self, state: np.ndarray | None) -> tuple[float, np.ndarray]:
        """(V_HJ, the HJ shield's safe action, floored by the anti-stall rule) at the true state."""
        from hjspar.wrappers.shield import safe_actions

        if self.hj_value is None or state is None:
            raise ValueError("SPAR's HJ variants: decide needs the car's true state and the HJ value")
        states = np.asarray(state, np.float64).reshape(1, -1)
        v, safe = safe_actions(self.hj_value, states, self.anti_stall.speed, self.anti_stall.accel)
        return float(v[0]), safe[0]

    def _hj_rescue(self, state: np.ndarray | None, value: float) -> Decision | None:
        """The HJ shield's decision at the true state: its safe control where V_HJ is below the
        variants' eps (or off the grid), None where it lets the action pass."""
        hj, hj_action = self.hj_safe_control(state)
        if hj >= self.config.hj_threshold:
            return None
        return Decision(hj_action, True, value, hj_control=True)

    @torch.no_grad()
    def decide(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        step: int,
        deterministic: bool = False,
        state: np.ndarray | None = None,
        l: float | None = None,
    ) -> Decision:
        """The intervention test at ``obs`` for the performance ``action``. The test reads the
        deterministic safety action (``safety_value``), and an intervention applies it (a sample
        of pi_S in training with ``sample_safety_action`` and the policy rule), floored by the
        anti-stall rule. With ``hj_fallback``, an
        action the learned test passes gets the HJ safe control where V_HJ(state) < hj_margin;
        before ``hj_handover_steps`` (in training) the HJ shield decides alone; with
        ``hj_shield`` it decides first wherever V_HJ(state) < hj_margin. ``l``: l(x) at
        ``obs`` (the env's ``lx``), which the residual critic needs."""
        cfg = self.config
        value, safe = self.safety_value(obs, l)
        if step < cfg.hj_handover_steps:
            rescue = self._hj_rescue(state, value)
            return rescue or Decision(np.asarray(action, dtype=np.float32), False, value)
        if cfg.hj_shield and (rescue := self._hj_rescue(state, value)):
            return rescue
        if cfg.intervention_test == "safety_action":
            unsafe = value <= cfg.margin
        else:
            x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(1, -1)
            u = torch.as_tensor(action, dtype=torch.float32, device=self.device).reshape(1, -1)
            unsafe = float(self.safety_q(self.safety_critic, x, u, self._l(l))[0]) < cfg.margin
        if not unsafe and cfg.hj_fallback and (rescue := self._hj_rescue(state, value)):
            return rescue
        if not unsafe:
            return Decision(np.asarray(action, dtype=np.float32), False, value)
        if self.config.sample_safety_action and not deterministic:
            x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(1, -1)
            safe = self.safety_action(x, deterministic=False)[0].cpu().numpy()
        return Decision(self.anti_stall.apply(safe, float(obs[-1])), True, value)

    def act_features(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The performance policy's action (the learner's; ``decide`` applies the safety layer)."""
        return self.performance.act_features(obs, deterministic)

    def act(
        self, observation: Mapping[str, Any], info: Mapping[str, Any], deterministic: bool = False
    ) -> np.ndarray:
        """hjspar's agent protocol: the shielded action for the env's observation dict; whether
        the safety policy chose it is left in ``self.intervened``."""
        if self.features is None:
            raise ValueError("act: this SPAR agent has no feature extractor (pass features=...)")
        obs = self.features.observation(observation)
        state, l = info.get("state"), info.get("lx")
        action = self.act_features(obs, deterministic)
        decision = self.decide(obs, action, self.total_steps, deterministic, state=state, l=l)
        self.intervened = decision.intervened
        return decision.action

    # --- learning -------------------------------------------------------------------------------

    def _next_safety_action(self, next_obs: torch.Tensor) -> torch.Tensor:
        """u' of the safety target: sampled from the current pi_S (the release), or pi'_S(x')."""
        if self.safety_actor_target is not None:
            return self.safety_actor_target(next_obs)
        return self.safety_actor(next_obs, with_log_prob=False)[0]

    def safety_target(self, batch: Batch, gamma: float) -> torch.Tensor:
        """The safety Bellman target y of every transition (no gradient): the target critic at
        x' and u' from pi_S, or its max over the grid's u' (``target_rule="max"``)."""
        target_critic = self.safety_critic_target
        with torch.no_grad():
            if self.config.target_rule == "max":
                next_q = self.max_safety_q(target_critic, batch.next_obs, batch.l_next)
            else:
                next_action = self._next_safety_action(batch.next_obs)
                next_q = self.safety_q(target_critic, batch.next_obs, next_action, batch.l_next)
            return safety_bellman_target(
                batch.l, next_q, batch.done, gamma, batch.failure, self.config.failure_value
            )

    def safety_critic_loss(self, batch: Batch, gamma: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Mean squared error of Q_S(x, u) against the safety Bellman target."""
        target = self.safety_target(batch, gamma)
        q = self.safety_q(self.safety_critic, batch.obs, batch.action, batch.l)
        loss = ((q - target) ** 2).mean()
        return loss, {"safety_critic_loss": loss, "safety_q_values": q.mean(), "safety_target": target.mean()}

    def safety_actor_loss(self, batch: Batch) -> torch.Tensor:
        """alpha_S log pi_S(u | x) - A_S(x, u), u ~ pi_S(x), averaged (-A_S(x, pi_S(x)) when
        deterministic; R in place of A_S for the residual critic). V_S(x) and l(x) do not depend
        on u, so this maximises Q_S too. The average runs over the minibatch's states and the
        batch's ``rescue_obs`` (``rescue_batch``), where there are any."""
        obs = batch.obs
        if "rescue_obs" in batch:
            obs = torch.cat([obs, batch.rescue_obs])
        if self.config.safety_actor == "deterministic":
            return -self.safety_objective(obs, self.safety_actor(obs)).mean()
        action, log_prob = self.safety_actor(obs)
        assert log_prob is not None
        objective = self.safety_objective(obs, action)
        return (self.config.safety_alpha * log_prob - objective).mean()

    def update(self, batch: Batch, step: int) -> dict[str, float]:
        """Algorithm 1's inner loop on one minibatch at training step ``step``."""
        sac, gamma = self.performance, self.gamma(step)
        # 1. critics: SAC's twins and Q_S (no shared parameters: one backward pass for both)
        twin_loss, logs = sac.critic_loss(batch)
        safety_loss, safety_logs = self.safety_critic_loss(batch, gamma)
        optimizer_step([sac.critic_optimizer, self.safety_critic_optimizer], twin_loss + safety_loss)
        # 2. actors, each through its own (just updated) critic; the critics get no gradient
        actor_loss, log_prob = sac.actor_loss(batch)
        safety_actor_loss = self.safety_actor_loss(batch)
        optimizer_step(
            [sac.actor_optimizer, self.safety_actor_optimizer],
            actor_loss + safety_actor_loss,
            inputs=sac.actor_flat.tensors + self.safety_actor_flat.tensors,
        )
        # 3. targets
        sac.update_targets()
        polyak_update(self.safety_critic_flat, self.safety_critic_target_flat, self.config.safety_tau)
        if self.safety_actor_target is not None:
            polyak_update(self.safety_actor_flat, self.safety_actor_target_flat, self.config.safety_tau)
        losses = {k: v.item() for k, v in (logs | safety_logs).items()}
        losses.update(
            actor_loss=actor_loss.item(),
            safety_actor_loss=safety_actor_loss.item(),
            entropy=-log_prob.detach().mean().item(),
            safety_gamma=gamma,
        )
        losses.update(sac.update_alpha(log_prob))
        return losses

    # --- checkpoints ----------------------------------------------------------------------------

    def __deepcopy__(self, memo: dict[int, Any]) -> SPAR:
        """A copy through the state dict (see ``SAC.__deepcopy__``); the encoder is shared."""
        with torch.random.fork_rng(devices=[]):
            twin = SPAR(self.config, self.features, self.device, self.total_steps, self.hj_value)
        twin.load_state_dict(copy.deepcopy(self.state_dict(), memo))
        return twin

    def _state_names(self) -> tuple[str, ...]:
        names = (
            "safety_actor",
            "safety_critic",
            "safety_critic_target",
            "safety_actor_optimizer",
            "safety_critic_optimizer",
        )
        return (*names, "safety_actor_target") if self.safety_actor_target is not None else names

    def state_dict(self) -> dict[str, Any]:
        state = {name: getattr(self, name).state_dict() for name in self._state_names()}
        return {"performance": self.performance.state_dict(), **state}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.performance.load_state_dict(state["performance"])
        for name in self._state_names():
            getattr(self, name).load_state_dict(state[name])
