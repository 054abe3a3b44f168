"""Soft actor-critic (Haarnoja et al. 2018) on the frozen-VAE features, as SPAR's release ran it.

One object holds the squashed-Gaussian actor, twin Q critics (one two-member ``QEnsemble``) and
their Polyak-averaged targets; ``update`` is one gradient step of both on a replay minibatch,
built from ``critic_loss`` and ``actor_loss`` (SPAR steps its safety pair alongside them). The
hyperparameters live in ``SACConfig`` (SPAR's released values by default, shared/L2R_TASK.md).

``act(observation, info, deterministic)`` follows hjspar's agent protocol (the env's observation
dict in, a normalised [steer, accel] out); the trainer calls the learner protocol
(``hjspar.agents.base.Learner``: ``act_features``, ``decide``, ``update``) on the vectors it
already encoded for the replay buffer. SAC has no safety layer of its own: SafeSAC is SAC inside
the HJ shield, which lives in the env (``hjspar.wrappers.SafetyShield``).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from hjspar.agents.base import AntiStall, Decision
from hjspar.nn.features import FeatureExtractor
from hjspar.nn.flat import FlatAdam, FlatParameters, flat_copy, polyak_update
from hjspar.nn.networks import ACTION_DIM, QEnsemble, SquashedGaussianActor

if TYPE_CHECKING:
    from hjspar.training.replay import Batch

# SPAR/SafeSAC clip the learner's normalised accel to [-0.125, 1]: gentle braking at most.
LEARNER_ACCEL_MIN = -0.125

__all__ = [
    "LEARNER_ACCEL_MIN",
    "SAC",
    "SACConfig",
    "clip_learner_action",
    "make_adam",
    "optimizer_step",
]


@dataclasses.dataclass
class SACConfig:
    """SAC's hyperparameters (defaults: SPAR's release).

    Attributes:
        lr: Adam learning rate of the actor, the critics and (if tuned) the entropy weight.
        batch_size: minibatch size per update.
        gamma: discount of the performance return.
        tau: Polyak step of the critic targets (target <- tau * online + (1 - tau) * target).
        alpha: fixed entropy weight, or the initial one when ``autotune_alpha``.
        autotune_alpha: tune alpha towards ``target_entropy`` (SAC v2); off in SPAR's release.
        target_entropy: entropy target for tuning; None: -action dimension.
        clip_accel: clip the learner's normalised accel to [LEARNER_ACCEL_MIN, 1] (SPAR's release).
        anti_stall_speed, anti_stall_accel: below ``anti_stall_speed`` m/s the normalised accel
            of the learner's action is at least ``anti_stall_accel`` (``AntiStall``; the release
            floors every action of its agents when the car is nearly stopped). Speed 0 disables.
    """

    lr: float = 3e-3
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    alpha: float = 0.2
    autotune_alpha: bool = False
    target_entropy: float | None = None
    clip_accel: bool = True
    anti_stall_speed: float = 2.0
    anti_stall_accel: float = 0.3

    def __post_init__(self) -> None:
        AntiStall(self.anti_stall_speed, self.anti_stall_accel)  # validates
        for name in ("lr", "alpha"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau: expected in (0, 1], got {self.tau}")
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma: expected in [0, 1), got {self.gamma}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size: expected >= 1, got {self.batch_size}")

    @property
    def anti_stall(self) -> AntiStall:
        return AntiStall(self.anti_stall_speed, self.anti_stall_accel)


def clip_learner_action(action: np.ndarray, clip_accel: bool = True) -> np.ndarray:
    """The normalised action the env receives: float32, accel clipped as SPAR's release did."""
    out = np.asarray(action, dtype=np.float32).copy()
    if clip_accel:
        out[..., 1] = np.clip(out[..., 1], LEARNER_ACCEL_MIN, 1.0)
    return out


def make_adam(params: Iterable[torch.Tensor], lr: float) -> torch.optim.Adam:
    """Adam, fused into one kernel where this torch supports it (several times faster here: the
    networks are small, so per-tensor overhead dominates an update)."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(params, lr=lr)


def optimizer_step(
    optimizers: Iterable[torch.optim.Optimizer], loss: torch.Tensor, inputs: list[torch.Tensor] | None = None
) -> None:
    """One backward pass of ``loss`` and a step of each optimizer. With ``inputs`` the gradient
    reaches only those tensors (an actor's loss through a critic leaves the critic alone)."""
    optimizers = list(optimizers)
    for optimizer in optimizers:
        optimizer.zero_grad(set_to_none=True)
    loss.backward(inputs=inputs)
    for optimizer in optimizers:
        optimizer.step()


class SAC:
    """Soft actor-critic with twin critics and clipped double-Q targets (a ``Learner``)."""

    def __init__(
        self,
        config: SACConfig | None = None,
        features: FeatureExtractor | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.config = config or SACConfig()
        self.features = features
        self.device = torch.device(device)
        self.anti_stall = self.config.anti_stall
        cfg = self.config
        self.actor = SquashedGaussianActor().to(self.device)
        self.critic = QEnsemble(2).to(self.device)  # Q1, Q2 in one batched chain
        # each network's parameters in one buffer: one-tensor optimizer steps and target updates
        self.actor_flat = FlatParameters(self.actor)
        self.critic_flat = FlatParameters(self.critic)
        self.critic_target, self.critic_target_flat = flat_copy(self.critic)
        self.actor_optimizer = FlatAdam(self.actor_flat, cfg.lr)
        self.critic_optimizer = FlatAdam(self.critic_flat, cfg.lr)
        self.log_alpha = torch.tensor(float(np.log(cfg.alpha)), device=self.device, requires_grad=True)
        self.alpha_optimizer = make_adam([self.log_alpha], cfg.lr)
        self.target_entropy = cfg.target_entropy if cfg.target_entropy is not None else -float(ACTION_DIM)

    @property
    def alpha(self) -> float:
        return self.log_alpha.detach().exp().item()

    # --- acting ---------------------------------------------------------------------------------

    @torch.no_grad()
    def policy_action(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The actor's raw action in [-1, 1]^2 for one (33,) observation vector."""
        x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(1, -1)
        action, _ = self.actor(x, deterministic=deterministic, with_log_prob=False)
        return action[0].cpu().numpy()

    def act_features(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The action the env receives for one observation vector: accel clipped as configured,
        then floored by the anti-stall rule at the observation's speed (its last entry)."""
        action = clip_learner_action(self.policy_action(obs, deterministic), self.config.clip_accel)
        return self.anti_stall.apply(action, float(obs[-1]))

    def decide(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        step: int,
        deterministic: bool = False,
        state: np.ndarray | None = None,
        l: float | None = None,
    ) -> Decision:
        """No safety layer of its own: the action passes (SafeSAC's shield is in the env)."""
        return Decision(np.asarray(action, dtype=np.float32), False, float("nan"))

    def act(
        self, observation: Mapping[str, Any], info: Mapping[str, Any], deterministic: bool = False
    ) -> np.ndarray:
        """hjspar's agent protocol: the env's observation dict -> normalised [steer, accel]."""
        if self.features is None:
            raise ValueError("act: this SAC agent has no feature extractor (pass features=...)")
        return self.act_features(self.features.observation(observation), deterministic)

    # --- learning -------------------------------------------------------------------------------

    def critic_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Both critics' squared soft Bellman error, summed, against the clipped double-Q target
        y = r + gamma (1 - done) (min(Q1', Q2')(x', a') - alpha log pi(a' | x')), a' ~ pi(x')."""
        with torch.no_grad():
            next_action, next_log_prob = self.actor(batch.next_obs)
            next_q = self.critic_target(batch.next_obs, next_action).min(0).values
            alpha = self.log_alpha.exp()
            target = batch.reward + self.config.gamma * (1.0 - batch.done) * (next_q - alpha * next_log_prob)
        q = self.critic(batch.obs, batch.action)  # (2, N)
        member_losses = ((q - target) ** 2).mean(1)
        logs = {"qf1_loss": member_losses[0], "qf2_loss": member_losses[1], "qf1_values": q[0].mean()}
        return member_losses.sum(), logs

    def actor_loss(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """(alpha log pi(a | x) - min(Q1, Q2)(x, a) averaged over a ~ pi(x), the log-probabilities).
        Step it with ``inputs=self.actor_flat.tensors`` so that the critics' gradients stay as they are."""
        action, log_prob = self.actor(batch.obs)
        assert log_prob is not None
        q_pi = self.critic(batch.obs, action).min(0).values
        return (self.log_alpha.exp().detach() * log_prob - q_pi).mean(), log_prob

    def update_alpha(self, log_prob: torch.Tensor) -> dict[str, float]:
        if not self.config.autotune_alpha:
            return {"alpha": self.alpha}
        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        optimizer_step([self.alpha_optimizer], alpha_loss)
        return {"alpha_loss": alpha_loss.item(), "alpha": self.alpha}

    def update_targets(self) -> None:
        polyak_update(self.critic_flat, self.critic_target_flat, self.config.tau)

    def update(self, batch: Batch, step: int = 0) -> dict[str, float]:
        """One critic step, one actor step (and alpha step), then the target update."""
        critic_loss, logs = self.critic_loss(batch)
        optimizer_step([self.critic_optimizer], critic_loss)
        actor_loss, log_prob = self.actor_loss(batch)
        optimizer_step([self.actor_optimizer], actor_loss, inputs=self.actor_flat.tensors)
        losses = {k: v.item() for k, v in logs.items()}
        losses["actor_loss"] = actor_loss.item()
        losses["entropy"] = -log_prob.detach().mean().item()
        losses.update(self.update_alpha(log_prob))
        self.update_targets()
        return losses

    # --- checkpoints ----------------------------------------------------------------------------

    def __deepcopy__(self, memo: dict[int, Any]) -> SAC:
        """A copy through the state dict: copying the modules one by one would break their
        parameters' views of the flat buffers the optimizers step. The encoder is shared."""
        with torch.random.fork_rng(devices=[]):  # a new SAC draws initial weights: keep the RNG
            twin = SAC(self.config, self.features, self.device)
        twin.load_state_dict(copy.deepcopy(self.state_dict(), memo))
        return twin

    _MODULES = ("actor", "critic", "critic_target")
    _OPTIMIZERS = ("actor_optimizer", "critic_optimizer", "alpha_optimizer")

    def state_dict(self) -> dict[str, Any]:
        state = {name: getattr(self, name).state_dict() for name in (*self._MODULES, *self._OPTIMIZERS)}
        state["log_alpha"] = self.log_alpha.detach().cpu()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for name in (*self._MODULES, *self._OPTIMIZERS):
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"].to(self.device))
