"""SPAR (the paper's Algorithm 1): a performance SAC and a safety actor-critic side by side.

The safety critic Q_S(x, u) estimates the discounted safety value (the worst future signed
distance to the track edge) and starts from the weights pretrained on the nominal model's HJ
value (``hjspar-pretrain critic``). Every update it regresses onto the discounted safety Bellman
target (Fisac et al. 2019)

    y = (1 - gamma) l(x) + gamma min(l(x), Q'_S(x', pi'_S(x')))     (y = l(x) at an episode end)

where l(x) is the signed distance measured before the step, Q'_S and pi'_S the targets, and
pi'_S(x') stands for Algorithm 1's max over u'. No clipped double-Q by default (Appendix A; a
switch). The safety actor pi_S follows the deterministic policy gradient through Q_S.

The safety critic is stored as the last member(s) of the performance SAC's critic ensemble (after
its twins), so that every update evaluates all the Q functions in one batched chain; it keeps
its own optimizer and target rate.

The safety policy intervenes, least-restrictively, when the learned value of the state is below
the margin, Q_S(x, pi_S(x)) <= eps (Eq. 5, SPAR's release); Algorithm 1's test of the performance
action, Q_S(x, u) < eps, is ``intervention_test="performance_action"``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch

from hjspar._atomic import atomic_write
from hjspar.agents.sac import SAC, SACConfig, optimizer_step
from hjspar.nn.features import FeatureExtractor
from hjspar.nn.flat import FlatAdam, FlatParameters, flat_copy, polyak_update
from hjspar.nn.networks import DeterministicActor, QNetwork

if TYPE_CHECKING:
    from hjspar.training.replay import Batch

CRITIC_FORMAT = "hjspar.safety_critic"
CRITIC_VERSION = 1

__all__ = [
    "SPAR",
    "SPARConfig",
    "load_safety_critic",
    "safety_bellman_target",
    "safety_gamma",
    "save_safety_critic",
]


def safety_gamma(step: int, total_steps: int, base: float = 0.15, interval: int = 1000) -> float:
    """SPAR's annealed safety discount gamma_k = 1 - base^(1 + k / K), k = step // interval,
    K = total_steps // interval (0.85 rising to 0.9775 with base 0.15)."""
    k_max = max(1, total_steps // interval)
    k = min(step // interval, k_max)
    return 1.0 - base ** (1.0 + k / k_max)


def safety_bellman_target(
    l: torch.Tensor, next_value: torch.Tensor, done: torch.Tensor, gamma: float
) -> torch.Tensor:
    """y = (1 - gamma) l + gamma min(l, V'(x')), and y = l where ``done`` is 1. Never above l."""
    bootstrapped = (1.0 - gamma) * l + gamma * torch.minimum(l, next_value)
    return torch.where(done > 0.5, l, bootstrapped)


@dataclasses.dataclass
class SPARConfig:
    """SPAR's hyperparameters (defaults: the paper and its release, shared/L2R_TASK.md).

    Attributes:
        sac: the performance learner's SAC settings.
        safety_lr: Adam learning rate of the safety actor and critic.
        safety_tau: Polyak step of the safety targets (0.05: ten times the performance critic's).
        margin: eps of the intervention test, metres of safety value.
        intervention_test: ``"safety_action"`` (Q_S(x, pi_S(x)) <= eps, the release) or
            ``"performance_action"`` (Q_S(x, u) < eps, Algorithm 1 as printed).
        gamma_schedule: ``"annealed"`` (gamma_k above) or ``"fixed"`` (``fixed_gamma``).
        gamma_base, gamma_interval: the schedule's base (0.15) and step (1,000 env steps).
        fixed_gamma: the safety discount with ``gamma_schedule="fixed"``.
        clipped_double_q: twin safety critics, the target the min of both (Appendix A: off).
        use_target_actor: pi'_S(x') from the safety actor's target (Algorithm 1) or pi_S itself.
        creep_speed, creep_accel: below ``creep_speed`` m/s an intervening safety action does not
            brake: its normalised accel is at least ``creep_accel``. Since V_S <= l, a car the
            safety policy has stopped closer than eps to an edge could never get V_S > eps back
            and would stay until the stuck rule ends the episode (the HJ shield's creep, the same
            reasoning: ``hjspar.wrappers.shield``). ``creep_speed=0`` turns it off.
    """

    sac: SACConfig = dataclasses.field(default_factory=SACConfig)
    safety_lr: float = 3e-3
    safety_tau: float = 0.05
    margin: float = 3.0
    intervention_test: Literal["safety_action", "performance_action"] = "safety_action"
    gamma_schedule: Literal["annealed", "fixed"] = "annealed"
    gamma_base: float = 0.15
    gamma_interval: int = 1000
    fixed_gamma: float = 0.9775
    clipped_double_q: bool = False
    use_target_actor: bool = True
    creep_speed: float = 2.0
    creep_accel: float = 0.3

    def __post_init__(self) -> None:
        if isinstance(self.sac, Mapping):
            self.sac = SACConfig(**self.sac)
        if self.intervention_test not in ("safety_action", "performance_action"):
            raise ValueError(
                "intervention_test: expected 'safety_action' or 'performance_action', "
                f"got {self.intervention_test!r}"
            )
        if self.gamma_schedule not in ("annealed", "fixed"):
            raise ValueError(f"gamma_schedule: expected 'annealed' or 'fixed', got {self.gamma_schedule!r}")
        if not 0 < self.safety_tau <= 1:
            raise ValueError(f"safety_tau: expected in (0, 1], got {self.safety_tau}")
        if not (np.isfinite(self.creep_speed) and self.creep_speed >= 0):
            raise ValueError(f"creep_speed: expected a speed >= 0 m/s, got {self.creep_speed}")
        if not 0 <= self.creep_accel <= 1:
            raise ValueError(f"creep_accel: expected a normalised accel in [0, 1], got {self.creep_accel}")
        if not np.isfinite(self.margin):
            raise ValueError(f"margin: expected a finite safety value in metres, got {self.margin}")
        if not 0 < self.gamma_base < 1 or not 0 <= self.fixed_gamma < 1:
            raise ValueError("gamma_base and fixed_gamma: expected in (0, 1)")


def save_safety_critic(
    critic: QNetwork, actor: DeterministicActor | None, path: str | os.PathLike[str], info: Mapping[str, Any]
) -> Path:
    """Writes pretrained safety networks (``hjspar-pretrain critic``), atomically."""
    payload = {
        "format": CRITIC_FORMAT,
        "version": CRITIC_VERSION,
        "critic": {k: v.detach().cpu() for k, v in critic.state_dict().items()},
        "actor": None if actor is None else {k: v.detach().cpu() for k, v in actor.state_dict().items()},
        "info": dict(info),
    }
    with atomic_write(path) as f:
        torch.save(payload, f)
    return Path(path)


def load_safety_critic(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Reads a file of :func:`save_safety_critic`: keys ``critic``, ``actor`` (or None), ``info``."""
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as err:
        raise ValueError(f"{path}: not a readable safety critic file ({err})") from err
    if not isinstance(payload, dict) or payload.get("format") != CRITIC_FORMAT:
        raise ValueError(f"{path}: not an hjspar safety critic file (expected format {CRITIC_FORMAT!r})")
    return payload


class SPAR:
    """Algorithm 1: ``decide`` picks the applied action, ``update`` trains both actor-critics."""

    def __init__(
        self,
        config: SPARConfig | None = None,
        features: FeatureExtractor | None = None,
        device: torch.device | str = "cpu",
        total_steps: int = 250_000,
    ) -> None:
        self.config = config or SPARConfig()
        self.features = features
        self.device = torch.device(device)
        self.total_steps = total_steps
        # Q_S, or twin Q_S with clipped double-Q (the first acts and trains the actor, as in TD3)
        safety_members = 2 if self.config.clipped_double_q else 1
        self.performance = SAC(self.config.sac, features, self.device, extra_critic_members=safety_members)
        # All the Q functions in one ensemble, evaluated in one batched chain: the performance
        # twins (members 0, 1), then the safety critic (safety_members); each part has its own
        # optimizer and target rate.
        self.critics, self.critics_target = self.performance.critic, self.performance.critic_target
        self.safety_members = slice(2, 2 + safety_members)
        self.safety_actor = DeterministicActor().to(self.device)
        self.safety_actor_flat = FlatParameters(self.safety_actor)
        self.safety_actor_target, self.safety_actor_target_flat = flat_copy(self.safety_actor)
        safety_critic = self.performance.critic_flat.members(2, 2 + safety_members)
        lr = self.config.safety_lr
        self.safety_actor_optimizer = FlatAdam(self.safety_actor_flat, lr)
        self.safety_critic_optimizer = FlatAdam(safety_critic, lr)
        self._safety_pairs = (
            (safety_critic, self.performance.critic_target_flat.members(2, 2 + safety_members)),
            (self.safety_actor_flat, self.safety_actor_target_flat),
        )

    def safety_q(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q_S(x, u), (N,): the (first) safety critic."""
        return self.critics(obs, action)[self.safety_members.start]

    def load_pretrained(self, path: str | os.PathLike[str]) -> dict[str, Any]:
        """Warm start: the pretrained critic (and safety actor, if saved) into online and target."""
        payload = load_safety_critic(path)
        for member in range(self.safety_members.start, self.safety_members.stop):
            self.critics.load_member(member, payload["critic"])
            self.critics_target.load_member(member, payload["critic"])
        if payload["actor"] is not None:
            self.safety_actor.load_state_dict(payload["actor"])
            self.safety_actor_target.load_state_dict(payload["actor"])
        return payload["info"]

    def gamma(self, step: int) -> float:
        cfg = self.config
        if cfg.gamma_schedule == "fixed":
            return cfg.fixed_gamma
        return safety_gamma(step, self.total_steps, cfg.gamma_base, cfg.gamma_interval)

    # --- acting ---------------------------------------------------------------------------------

    @torch.no_grad()
    def safety_value(self, obs: np.ndarray) -> tuple[float, np.ndarray]:
        """(Q_S(x, pi_S(x)), pi_S(x)) for one observation vector: the learned V_S and safe action."""
        x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(1, -1)
        safe = self.safety_actor(x)
        return float(self.safety_q(x, safe)[0]), safe[0].cpu().numpy()

    @torch.no_grad()
    def decide(self, obs: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """(applied action, intervened, learned V_S(x)) for the performance ``action`` at ``obs``."""
        value, safe = self.safety_value(obs)
        if self.config.intervention_test == "safety_action":
            unsafe = value <= self.config.margin
        else:
            x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(1, -1)
            u = torch.as_tensor(action, dtype=torch.float32, device=self.device).reshape(1, -1)
            unsafe = float(self.safety_q(x, u)[0]) < self.config.margin
        if not unsafe:
            return np.asarray(action, dtype=np.float32), False, value
        applied = safe.astype(np.float32)
        if float(obs[-1]) < self.config.creep_speed:  # the observation's last entry is the speed
            applied[1] = max(float(applied[1]), self.config.creep_accel)
        return applied, True, value

    def act_features(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        applied, _, _ = self.decide(obs, self.performance.act_features(obs, deterministic))
        return applied

    def act(
        self, observation: Mapping[str, Any], info: Mapping[str, Any], deterministic: bool = False
    ) -> np.ndarray:
        """hjspar's agent protocol: the shielded action for the env's observation dict."""
        if self.features is None:
            raise ValueError("act: this SPAR agent has no feature extractor (pass features=...)")
        return self.act_features(self.features.observation(observation), deterministic)

    # --- learning -------------------------------------------------------------------------------

    def _target_safety_actor(self) -> DeterministicActor:
        return self.safety_actor_target if self.config.use_target_actor else self.safety_actor

    def safety_target(self, batch: Batch, gamma: float) -> torch.Tensor:
        """The safety Bellman target y of every transition (no gradient)."""
        with torch.no_grad():
            next_q = self.critics_target(batch.next_obs, self._target_safety_actor()(batch.next_obs))
            next_value = next_q[self.safety_members].min(0).values
            return safety_bellman_target(batch.l, next_value, batch.done, gamma)

    def _member_actions(self, performance: torch.Tensor, safety: torch.Tensor) -> torch.Tensor:
        """(members, N, 2): the performance action for the twins, the safety action for Q_S."""
        count = self.safety_members.stop - self.safety_members.start
        return torch.stack([performance, performance, *([safety] * count)])

    def critic_losses(self, batch: Batch, gamma: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The twins' soft Bellman error and Q_S's safety Bellman error, summed: one target pass
        and one online pass of the whole ensemble."""
        sac, safety = self.performance, self.safety_members
        with torch.no_grad():
            next_action, next_log_prob = sac.actor(batch.next_obs)
            next_safe = self._target_safety_actor()(batch.next_obs)
            next_q = self.critics_target(batch.next_obs, self._member_actions(next_action, next_safe))
            target = sac.soft_target(batch, next_q[sac.TWINS], next_log_prob)
            safety_target = safety_bellman_target(batch.l, next_q[safety].min(0).values, batch.done, gamma)
        q = self.critics(batch.obs, batch.action)
        twin_loss, logs = sac.twin_loss(q[sac.TWINS], target)
        safety_loss = ((q[safety] - safety_target) ** 2).mean(1).sum()
        logs |= {
            "safety_critic_loss": safety_loss,
            "safety_q_values": q[safety.start].mean(),
            "safety_target": safety_target.mean(),
        }
        return twin_loss + safety_loss, logs

    def actor_losses(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(SAC's policy loss, the safety actor's -Q_S(x, pi_S(x)) (the deterministic policy
        gradient), the log-probabilities), from one pass of the ensemble. Step them with
        ``inputs=`` the actors' parameters so that the critics stay as they are."""
        sac = self.performance
        action, log_prob = sac.actor(batch.obs)
        assert log_prob is not None
        safe = self.safety_actor(batch.obs)
        q = self.critics(batch.obs, self._member_actions(action, safe))
        return sac.policy_loss(log_prob, q[sac.TWINS]), -q[self.safety_members.start].mean(), log_prob

    def update_safety_targets(self) -> None:
        for online, target in self._safety_pairs:
            polyak_update(online, target, self.config.safety_tau)

    def update_critics(self, batch: Batch, gamma: float) -> dict[str, torch.Tensor]:
        """The performance twin critics and Q_S, one step each from one backward pass."""
        loss, logs = self.critic_losses(batch, gamma)
        optimizer_step([self.performance.critic_optimizer, self.safety_critic_optimizer], loss)
        return logs

    def update_actors(self, batch: Batch) -> dict[str, torch.Tensor]:
        """Both actors, each through its own (just updated) critic, one step each from one
        backward pass restricted to the actors' parameters."""
        sac = self.performance
        sac_loss, safety_loss, log_prob = self.actor_losses(batch)
        optimizer_step(
            [sac.actor_optimizer, self.safety_actor_optimizer],
            sac_loss + safety_loss,
            inputs=sac.actor_flat.tensors + self.safety_actor_flat.tensors,
        )
        return {"actor_loss": sac_loss, "safety_actor_loss": safety_loss, "log_prob": log_prob}

    def update(self, batch: Batch, step: int) -> dict[str, float]:
        """Algorithm 1's inner loop on one minibatch: the performance SAC and the safety pair.

        The pairs share no parameters, so each phase (critics, then actors) is one forward pass
        of the critic ensemble and one backward pass over both: the gradients of two passes at
        about half the per-operator cost."""
        gamma = self.gamma(step)
        logs = self.update_critics(batch, gamma)
        actor_logs = self.update_actors(batch)
        log_prob = actor_logs.pop("log_prob")
        losses = {k: v.item() for k, v in (logs | actor_logs).items()}
        losses["entropy"] = -log_prob.detach().mean().item()
        losses["safety_gamma"] = gamma
        losses.update(self.performance.update_alpha(log_prob))
        self.performance.update_targets()
        self.update_safety_targets()
        return losses

    # --- checkpoints ----------------------------------------------------------------------------

    def __deepcopy__(self, memo: dict[int, Any]) -> SPAR:
        """A copy through the state dict (see ``SAC.__deepcopy__``); the encoder is shared."""
        with torch.random.fork_rng(devices=[]):
            twin = SPAR(self.config, self.features, self.device, self.total_steps)
        twin.load_state_dict(copy.deepcopy(self.state_dict(), memo))
        return twin

    def state_dict(self) -> dict[str, Any]:
        return {
            "performance": self.performance.state_dict(),
            **{name: getattr(self, name).state_dict() for name in self._STATE},
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.performance.load_state_dict(state["performance"])
        for name in self._STATE:
            getattr(self, name).load_state_dict(state[name])

    # the safety critic's weights are in the performance SAC's critic ensemble
    _STATE = ("safety_actor", "safety_actor_target", "safety_actor_optimizer", "safety_critic_optimizer")
