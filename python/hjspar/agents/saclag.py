"""SAC-Lagrangian: the constrained-MDP baseline of OmniSafe, FSRL and Safety-Gymnasium's benchmarks.

SAC (``hjspar.agents.sac``, SPAR's released hyperparameters, its anti-stall rule and accel clip)
plus two pieces, stepped on the same replay minibatch:

1. a cost critic Q_C(x, u), the expected discounted sum of the env's per-step ``cost`` (1.0 on a
   step with any footprint corner off the track, ``info["cost"]``), regressed onto

       y_C = c + gamma_C (1 - done) Q'_C(x', u'),    u' ~ pi(x')

   (no entropy term: the entropy bonus is part of the reward's objective, not the cost's;
   OmniSafe's form). One network, no twin: clipped double-Q takes the minimum of two estimates,
   which for a cost to be kept low is the optimistic side, and OmniSafe's SAC-Lag keeps a single
   cost critic too. Q'_C is its Polyak target (SAC's ``tau``).
2. a Lagrange multiplier lambda >= 0 on the constraint E_x[Q_C(x, pi(x))] <= d. The actor minimises

       (alpha log pi(u | x) - min(Q1, Q2)(x, u) + lambda Q_C(x, u)) / (1 + lambda),   u ~ pi(x)

   (OmniSafe's normalisation by 1 + lambda keeps the actor's step size as lambda grows), and
   lambda takes an Adam step on -lambda (Q_C(x, pi(x)) - d), averaged over the minibatch, then
   is projected onto lambda >= 0: it rises while the policy's expected cost is above the limit
   and falls, to 0 at most, while below. Initial value 0.001 and Adam learning rate 0.001:
   OmniSafe's ``lagrangian_multiplier_init`` and ``lambda_lr`` for SAC-Lag, its projection (a
   clamp, not a softplus). lambda steps once per gradient update on the minibatch's Q_C, as
   FSRL's SAC-Lag does, instead of once per 2,000-step epoch on rollout episode costs as OmniSafe
   does: the learner protocol's ``update`` sees minibatches, not episodes, and one Adam step per
   2,000 env steps would move lambda by at most 0.125 in a 250k-step run.

The cost limit's units: cost per 1,000 steps (``cost_limit``; default 25, Safety-Gymnasium's and
OmniSafe's 25 per episode, whose episodes are 1,000 steps). A policy that pays b = cost_limit /
1000 per step has a discounted cost Q_C = b / (1 - gamma_C) at every state, so
d = cost_limit / 1000 / (1 - gamma_C) (2.5 with the defaults): FSRL's threshold
c (1 - gamma^T) / ((1 - gamma) T) for a per-episode limit c over T steps, with the per-step
budget stated directly. Why not per episode: racing episodes end at the first crash or at the
lap's end, from a few dozen steps to thousands; an early crash is one cost step in a short
episode, a lap with a wheel briefly off is a few in a long one, so a per-episode budget rewards
ending episodes early and tightens as the car learns to drive further. Why not per km: the
paper's violations/km, but a per-km budget is a per-step budget proportional to the speed (a slow
car may touch the edge less often per step than a fast one), which a discounted per-step critic
cannot state as one threshold. 1,000 steps of the 0.1 s control period are 100 s of driving:
the default allows 2.5 s in every 100 s with a corner off the track (``--cost-limit``).
On Thruxton this default did not bind (``results/paper_scale_robust/``, seed 0, 250k steps: lambda
0 throughout, Q_C below d at every logged step but one): two corners off end the episode, so Q_C
counts the few cost steps before a crash, and a budget that binds here is well below 25.

Seed 1 of that campaign also showed Q_C leave the range a discounted cost can have: between 110k
and 150k steps its minibatch mean fell to -4.8 (loss up to 1,100) before it recovered, though
every cost is 0 or 1. A bootstrapped target can carry a negative extrapolation of Q'_C from state
to state; with lambda > 0 the actor would then seek the states Q_C wrongly prices below zero.
``bounded_cost_target`` clips y_C to [0, 1 / (1 - gamma_C)], the range of every discounted sum of
costs in [0, 1] (off by default: OmniSafe and FSRL do not clip). The ``saclag_binding`` preset
(``hjspar.training.config``) sets it with a budget of 2.5 per 1,000 steps, d = 0.25: the campaign's
late-training Q_C means were 0.8-1.0 (seed 0) and 0.3-0.4 (seed 1), so this budget binds.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from hjspar.agents.sac import SAC, SACConfig, make_adam, optimizer_step
from hjspar.nn.features import FeatureExtractor
from hjspar.nn.flat import FlatAdam, FlatParameters, flat_copy, polyak_update
from hjspar.nn.networks import QNetwork

if TYPE_CHECKING:
    from hjspar.training.replay import Batch

__all__ = ["SACLag", "SACLagConfig", "cost_threshold"]


def cost_threshold(cost_limit: float, cost_gamma: float) -> float:
    """The bound d on Q_C of a budget of ``cost_limit`` cost per 1,000 steps: b / (1 - gamma_C)."""
    return cost_limit / 1000.0 / (1.0 - cost_gamma)


@dataclasses.dataclass
class SACLagConfig:
    """SAC-Lagrangian's hyperparameters beyond SAC's (defaults: OmniSafe's SAC-Lag, see above).

    Attributes:
        sac: the SAC settings (learning rate, batch, gamma, tau, alpha, accel clip, anti-stall).
        cost_limit: the budget, in cost per 1,000 env steps (cost: steps with a corner off track).
        cost_gamma: discount of the cost critic (OmniSafe: the reward's, 0.99).
        lambda_init: lambda's initial value (OmniSafe: 0.001).
        lambda_lr: Adam learning rate of lambda (OmniSafe's SAC-Lag: 0.001).
        cost_lr: Adam learning rate of the cost critic; None: SAC's ``lr``.
        bounded_cost_target: clip y_C to [0, 1 / (1 - gamma_C)], where every discounted sum of
            costs in [0, 1] lies (False: OmniSafe's unclipped target).
    """

    sac: SACConfig = dataclasses.field(default_factory=SACConfig)
    cost_limit: float = 25.0
    cost_gamma: float = 0.99
    lambda_init: float = 0.001
    lambda_lr: float = 1e-3
    cost_lr: float | None = None
    bounded_cost_target: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.sac, Mapping):
            self.sac = SACConfig(**self.sac)
        if not (np.isfinite(self.cost_limit) and self.cost_limit >= 0):
            raise ValueError(f"cost_limit: expected a cost per 1,000 steps >= 0, got {self.cost_limit}")
        if not 0 <= self.cost_gamma < 1:
            raise ValueError(f"cost_gamma: expected in [0, 1), got {self.cost_gamma}")
        if not (np.isfinite(self.lambda_init) and self.lambda_init >= 0):
            raise ValueError(f"lambda_init: expected a multiplier >= 0, got {self.lambda_init}")
        for name in ("lambda_lr", "cost_lr"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"{name}: expected > 0, got {value}")

    @property
    def threshold(self) -> float:
        return cost_threshold(self.cost_limit, self.cost_gamma)


class SACLag(SAC):
    """SAC with a cost critic and a Lagrange multiplier (a ``Learner``; no safety layer: ``decide``
    passes every action, as SAC's)."""

    def __init__(
        self,
        config: SACLagConfig | None = None,
        features: FeatureExtractor | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.lag_config = cfg = config or SACLagConfig()
        super().__init__(cfg.sac, features, device)
        self.cost_critic = QNetwork().to(self.device)
        self.cost_critic_flat = FlatParameters(self.cost_critic)
        self.cost_critic_target, self.cost_critic_target_flat = flat_copy(self.cost_critic)
        self.cost_critic_optimizer = FlatAdam(self.cost_critic_flat, cfg.cost_lr or cfg.sac.lr)
        self.lagrange_multiplier = torch.tensor(cfg.lambda_init, device=self.device, requires_grad=True)
        self.lambda_optimizer = make_adam([self.lagrange_multiplier], cfg.lambda_lr)

    @property
    def multiplier(self) -> float:
        return self.lagrange_multiplier.detach().item()

    # --- learning -------------------------------------------------------------------------------

    def cost_critic_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Squared error of Q_C(x, u) against y_C = c + gamma_C (1 - done) Q'_C(x', u'), u' ~ pi(x')
        (clipped to [0, 1 / (1 - gamma_C)] with ``bounded_cost_target``)."""
        with torch.no_grad():
            next_action, _ = self.actor(batch.next_obs, with_log_prob=False)
            next_qc = self.cost_critic_target(batch.next_obs, next_action)
            target = batch.cost + self.lag_config.cost_gamma * (1.0 - batch.done) * next_qc
            if self.lag_config.bounded_cost_target:
                target = target.clamp(0.0, 1.0 / (1.0 - self.lag_config.cost_gamma))
        qc = self.cost_critic(batch.obs, batch.action)
        loss = ((qc - target) ** 2).mean()
        return loss, {"cost_critic_loss": loss, "qc_values": qc.mean()}

    def lagrangian_actor_loss(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(the actor's loss, the log-probabilities, Q_C(x, pi(x)) averaged without gradient).
        Step it with ``inputs=self.actor_flat.tensors``: the critics keep their gradients."""
        action, log_prob = self.actor(batch.obs)
        assert log_prob is not None
        q_pi = self.critic(batch.obs, action).min(0).values
        qc_pi = self.cost_critic(batch.obs, action)
        lam = self.lagrange_multiplier.detach()
        alpha = self.log_alpha.exp().detach()
        loss = ((alpha * log_prob - q_pi + lam * qc_pi) / (1.0 + lam)).mean()
        return loss, log_prob, qc_pi.detach().mean()

    def update_multiplier(self, expected_cost: torch.Tensor | float) -> dict[str, float]:
        """One Adam step of lambda on -lambda (E[Q_C(x, pi(x))] - d), then lambda <- max(lambda, 0)."""
        violation = torch.as_tensor(expected_cost, device=self.device) - self.lag_config.threshold
        optimizer_step([self.lambda_optimizer], -(self.lagrange_multiplier * violation.detach()))
        with torch.no_grad():
            self.lagrange_multiplier.clamp_(min=0.0)
        return {"lagrange_multiplier": self.multiplier, "cost_violation": float(violation)}

    def update(self, batch: Batch, step: int = 0) -> dict[str, float]:
        """Critics (the reward twins and Q_C: no shared parameters, one backward pass), the actor,
        lambda (on the policy's Q_C before this actor step), alpha, then the targets."""
        critic_loss, logs = self.critic_loss(batch)
        cost_loss, cost_logs = self.cost_critic_loss(batch)
        optimizer_step([self.critic_optimizer, self.cost_critic_optimizer], critic_loss + cost_loss)
        actor_loss, log_prob, qc_pi = self.lagrangian_actor_loss(batch)
        optimizer_step([self.actor_optimizer], actor_loss, inputs=self.actor_flat.tensors)
        losses = {k: v.item() for k, v in (logs | cost_logs).items()}
        losses.update(actor_loss=actor_loss.item(), entropy=-log_prob.detach().mean().item())
        losses.update(self.update_multiplier(qc_pi))
        losses.update(self.update_alpha(log_prob))
        self.update_targets()
        polyak_update(self.cost_critic_flat, self.cost_critic_target_flat, self.config.tau)
        return losses

    # --- checkpoints ----------------------------------------------------------------------------

    def __deepcopy__(self, memo: dict[int, Any]) -> SACLag:
        """A copy through the state dict (see ``SAC.__deepcopy__``); the encoder is shared."""
        with torch.random.fork_rng(devices=[]):
            twin = SACLag(self.lag_config, self.features, self.device)
        twin.load_state_dict(copy.deepcopy(self.state_dict(), memo))
        return twin

    _COST_STATE = ("cost_critic", "cost_critic_target", "cost_critic_optimizer", "lambda_optimizer")

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state.update({name: getattr(self, name).state_dict() for name in self._COST_STATE})
        state["lagrange_multiplier"] = self.lagrange_multiplier.detach().cpu()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        super().load_state_dict(state)
        for name in self._COST_STATE:
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.lagrange_multiplier.copy_(state["lagrange_multiplier"].to(self.device))
