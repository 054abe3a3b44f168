"""Soft actor-critic (Haarnoja et al. 2018) on the frozen-VAE features, as SPAR's release ran it.

One object holds the squashed-Gaussian actor, twin Q critics and their Polyak-averaged targets;
``update`` is one gradient step of both on a replay minibatch. The hyperparameters live in
``SACConfig`` (SPAR's released values by default, shared/L2R_TASK.md).

``act(observation, info, deterministic)`` follows hjspar's agent protocol (the env's observation
dict in, a normalised [steer, accel] out); the trainer calls ``act_features`` on the vectors it
already encoded for the replay buffer.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hjspar.nn.features import FeatureExtractor
from hjspar.nn.networks import ACTION_DIM, QNetwork, SquashedGaussianActor

if TYPE_CHECKING:
    from hjspar.training.replay import Batch

# SPAR/SafeSAC clip the learner's normalised accel to [-0.125, 1]: gentle braking at most.
LEARNER_ACCEL_MIN = -0.125

__all__ = ["LEARNER_ACCEL_MIN", "SAC", "SACConfig", "clip_learner_action", "make_adam", "polyak_update"]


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
    """

    lr: float = 3e-3
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    alpha: float = 0.2
    autotune_alpha: bool = False
    target_entropy: float | None = None
    clip_accel: bool = True

    def __post_init__(self) -> None:
        for name in ("lr", "alpha"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau: expected in (0, 1], got {self.tau}")
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma: expected in [0, 1), got {self.gamma}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size: expected >= 1, got {self.batch_size}")


def clip_learner_action(action: np.ndarray, clip_accel: bool = True) -> np.ndarray:
    """The normalised action the env receives: float32, accel clipped as SPAR's release did."""
    out = np.asarray(action, dtype=np.float32).copy()
    if clip_accel:
        out[..., 1] = np.clip(out[..., 1], LEARNER_ACCEL_MIN, 1.0)
    return out


@torch.no_grad()
def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """target <- tau * online + (1 - tau) * target, as one fused lerp over all tensors."""
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


def make_adam(params: Iterable[torch.Tensor], lr: float) -> torch.optim.Adam:
    """Adam, fused into one kernel where this torch supports it (several times faster here: the
    networks are small, so per-tensor overhead dominates an update)."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(params, lr=lr)


def frozen_copy(module: nn.Module) -> nn.Module:
    target = copy.deepcopy(module)
    for p in target.parameters():
        p.requires_grad_(False)
    return target


class SAC:
    """Soft actor-critic with twin critics and clipped double-Q targets."""

    def __init__(
        self,
        config: SACConfig | None = None,
        features: FeatureExtractor | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.config = config or SACConfig()
        self.features = features
        self.device = torch.device(device)
        cfg = self.config
        self.actor = SquashedGaussianActor().to(self.device)
        self.q1, self.q2 = QNetwork().to(self.device), QNetwork().to(self.device)
        self.q1_target, self.q2_target = frozen_copy(self.q1), frozen_copy(self.q2)
        self.actor_optimizer = make_adam(self.actor.parameters(), cfg.lr)
        self.q_optimizer = make_adam([*self.q1.parameters(), *self.q2.parameters()], cfg.lr)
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
        """The action the env receives for one observation vector (accel clipped if configured)."""
        return clip_learner_action(self.policy_action(obs, deterministic), self.config.clip_accel)

    def act(
        self, observation: Mapping[str, Any], info: Mapping[str, Any], deterministic: bool = False
    ) -> np.ndarray:
        """hjspar's agent protocol: the env's observation dict -> normalised [steer, accel]."""
        if self.features is None:
            raise ValueError("act: this SAC agent has no feature extractor (pass features=...)")
        return self.act_features(self.features.observation(observation), deterministic)

    # --- learning -------------------------------------------------------------------------------

    def update(self, batch: Batch) -> dict[str, float]:
        """One critic step, one actor step (and alpha step), then the target update."""
        cfg = self.config
        alpha = self.log_alpha.exp().detach()

        with torch.no_grad():
            next_action, next_log_prob = self.actor(batch.next_obs)
            next_q = torch.min(
                self.q1_target(batch.next_obs, next_action), self.q2_target(batch.next_obs, next_action)
            )
            target = batch.reward + cfg.gamma * (1.0 - batch.done) * (next_q - alpha * next_log_prob)
        q1, q2 = self.q1(batch.obs, batch.action), self.q2(batch.obs, batch.action)
        q1_loss, q2_loss = F.mse_loss(q1, target), F.mse_loss(q2, target)
        self.q_optimizer.zero_grad(set_to_none=True)
        (q1_loss + q2_loss).backward()
        self.q_optimizer.step()

        for p in (*self.q1.parameters(), *self.q2.parameters()):
            p.requires_grad_(False)  # the actor's gradient must not reach the critics
        action, log_prob = self.actor(batch.obs)
        q_pi = torch.min(self.q1(batch.obs, action), self.q2(batch.obs, action))
        actor_loss = (alpha * log_prob - q_pi).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        for p in (*self.q1.parameters(), *self.q2.parameters()):
            p.requires_grad_(True)

        losses = {
            "qf1_loss": q1_loss.item(),
            "qf2_loss": q2_loss.item(),
            "qf1_values": q1.detach().mean().item(),
            "actor_loss": actor_loss.item(),
            "entropy": -log_prob.detach().mean().item(),
        }
        if cfg.autotune_alpha:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self.alpha_optimizer.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_optimizer.step()
            losses["alpha_loss"] = alpha_loss.item()
        losses["alpha"] = self.alpha

        polyak_update(self.q1, self.q1_target, cfg.tau)
        polyak_update(self.q2, self.q2_target, cfg.tau)
        return losses

    # --- checkpoints ----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        modules = ("actor", "q1", "q2", "q1_target", "q2_target")
        optimizers = ("actor_optimizer", "q_optimizer", "alpha_optimizer")
        state = {name: getattr(self, name).state_dict() for name in (*modules, *optimizers)}
        state["log_alpha"] = self.log_alpha.detach().cpu()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for name in ("actor", "q1", "q2", "q1_target", "q2_target"):
            getattr(self, name).load_state_dict(state[name])
        for name in ("actor_optimizer", "q_optimizer", "alpha_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"].to(self.device))
