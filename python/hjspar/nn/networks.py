"""SPAR's actor and critic networks (Table 2), on the features of the frozen VAE.

Every network reads an *observation vector* of ``OBSERVATION_DIM`` = 33 values: the VAE's 32-d
latent followed by the speed in m/s (what the replay buffer stores). Each network owns a speed
encoder (Table 2: Linear 1 -> 8, ReLU, Linear 8 -> 8) and concatenates its output to the latent,
giving the 40-d feature of the paper's Appendix C (``FEATURE_DIM``).

Deviations from Table 2 as printed:

1. The actors take the 40-d feature, not the table's 32 inputs: Appendix C feeds "a
   40-dimensional feature representation ... as input to both actor-critic networks", and the
   Q function's regressor input (42 = 32 + 8 + 2 action) confirms the critics see the speed.
2. The actor heads have 2 outputs (steer, accel), not 3: the L2R action is 2-D.
3. The speed is divided by ``SPEED_SCALE`` before the speed encoder (inputs of order 1).
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Normal
from torch.nn import functional as F

from hjspar.nn.vae import LATENT_DIM

SPEED_DIM = 8
FEATURE_DIM = LATENT_DIM + SPEED_DIM  # 40
OBSERVATION_DIM = LATENT_DIM + 1  # latent + speed (m/s): one replay-buffer row
ACTION_DIM = 2
SPEED_SCALE = 20.0  # m/s
ACTOR_HIDDEN = (64, 64, 32)
REGRESSOR_HIDDEN = (32, 64, 64, 32, 32)
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
LOG_2 = math.log(2.0)

__all__ = [
    "ACTION_DIM",
    "FEATURE_DIM",
    "OBSERVATION_DIM",
    "SPEED_SCALE",
    "DeterministicActor",
    "QNetwork",
    "SpeedEncoder",
    "SquashedGaussianActor",
    "mlp",
]


def mlp(sizes: tuple[int, ...], output_activation: type[nn.Module] | None = None) -> nn.Sequential:
    """Linear layers with ReLU between them (and after the last one if ``output_activation``)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
        elif output_activation is not None:
            layers.append(output_activation())
    return nn.Sequential(*layers)


class SpeedEncoder(nn.Module):
    """Table 2's speed encoder, 1 -> 8 (ReLU) -> 8, in front of every actor and critic."""

    def __init__(self) -> None:
        super().__init__()
        self.net = mlp((1, SPEED_DIM, SPEED_DIM))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        """(N, 33) observation vectors -> (N, 40) features."""
        if observation.ndim != 2 or observation.shape[1] != OBSERVATION_DIM:
            raise ValueError(
                f"observation: expected shape (N, {OBSERVATION_DIM}) (latent + speed), "
                f"got {tuple(observation.shape)}"
            )
        latent, speed = observation[:, :LATENT_DIM], observation[:, LATENT_DIM:]
        return torch.cat([latent, self.net(speed / SPEED_SCALE)], dim=1)


class SquashedGaussianActor(nn.Module):
    """SAC's policy: a Gaussian in pre-tanh space squashed into [-1, 1]^2 (Table 2's actor)."""

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.trunk = mlp((FEATURE_DIM, *ACTOR_HIDDEN), output_activation=nn.ReLU)
        self.mu_layer = nn.Linear(ACTOR_HIDDEN[-1], ACTION_DIM)
        self.log_std_layer = nn.Linear(ACTOR_HIDDEN[-1], ACTION_DIM)

    def forward(
        self, observation: torch.Tensor, deterministic: bool = False, with_log_prob: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(action in [-1, 1]^2, log-probability or None); the mean's tanh if deterministic."""
        h = self.trunk(self.speed_encoder(observation))
        mu = self.mu_layer(h)
        log_std = torch.clamp(self.log_std_layer(h), LOG_STD_MIN, LOG_STD_MAX)
        dist = Normal(mu, log_std.exp(), validate_args=False)  # checks cost more than the math here
        pre_tanh = mu if deterministic else dist.rsample()
        action = torch.tanh(pre_tanh)
        if not with_log_prob:
            return action, None
        # log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u)), the stable form of log(1 - tanh^2).
        log_prob = dist.log_prob(pre_tanh).sum(1)
        log_prob = log_prob - (2 * (torch.log(torch.tensor(2.0)) - pre_tanh - F.softplus(-2 * pre_tanh))).sum(
            1
        )
        return action, log_prob


class DeterministicActor(nn.Module):
    """SPAR's safety policy pi_S: Table 2's actor trunk with a tanh mean head, no noise."""

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.trunk = mlp((FEATURE_DIM, *ACTOR_HIDDEN), output_activation=nn.ReLU)
        self.mu_layer = nn.Linear(ACTOR_HIDDEN[-1], ACTION_DIM)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mu_layer(self.trunk(self.speed_encoder(observation))))


class QNetwork(nn.Module):
    """Table 2's Q function: speed encoder, then the regressor 42 -> 32 -> 64 -> 64 -> 32 -> 32 -> 1
    on [latent (32), encoded speed (8), action (2)]."""

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.regressor = mlp((FEATURE_DIM + ACTION_DIM, *REGRESSOR_HIDDEN, 1))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(N,) values."""
        if action.ndim != 2 or action.shape[1] != ACTION_DIM:
            raise ValueError(f"action: expected shape (N, {ACTION_DIM}), got {tuple(action.shape)}")
        x = torch.cat([self.speed_encoder(observation), action], dim=1)
        return self.regressor(x).squeeze(1)
