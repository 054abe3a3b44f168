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
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)

__all__ = [
    "ACTION_DIM",
    "FEATURE_DIM",
    "OBSERVATION_DIM",
    "SPEED_SCALE",
    "DeterministicActor",
    "DuelingQNetwork",
    "QEnsemble",
    "QNetwork",
    "ResidualQNetwork",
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


def linear_layers(sequential: nn.Sequential) -> list[nn.Linear]:
    """The linear layers of an :func:`mlp`, for :func:`relu_chain`."""
    return [m for m in sequential if isinstance(m, nn.Linear)]


def relu_chain(layers: list[nn.Linear], x: torch.Tensor, relu_last: bool = False) -> torch.Tensor:
    """What the :func:`mlp` of ``layers`` computes, called functionally: on batch-256 CPU updates
    the module calls of a Sequential cost as much as the small layers' arithmetic."""
    last = len(layers) - 1
    for i, layer in enumerate(layers):
        x = F.linear(x, layer.weight, layer.bias)
        if i < last or relu_last:
            x = torch.relu(x)
    return x


class SpeedEncoder(nn.Module):
    """Table 2's speed encoder, 1 -> 8 (ReLU) -> 8, in front of every actor and critic."""

    def __init__(self) -> None:
        super().__init__()
        self.net = mlp((1, SPEED_DIM, SPEED_DIM))
        self._layers = linear_layers(self.net)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        """(N, 33) observation vectors -> (N, 40) features."""
        if observation.ndim != 2 or observation.shape[1] != OBSERVATION_DIM:
            raise ValueError(
                f"observation: expected shape (N, {OBSERVATION_DIM}) (latent + speed), "
                f"got {tuple(observation.shape)}"
            )
        latent, speed = observation[:, :LATENT_DIM], observation[:, LATENT_DIM:]
        return torch.cat([latent, relu_chain(self._layers, speed / SPEED_SCALE)], dim=1)


class SquashedGaussianActor(nn.Module):
    """SAC's policy: a Gaussian in pre-tanh space squashed into [-1, 1]^2 (Table 2's actor)."""

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.trunk = mlp((FEATURE_DIM, *ACTOR_HIDDEN), output_activation=nn.ReLU)
        self.mu_layer = nn.Linear(ACTOR_HIDDEN[-1], ACTION_DIM)
        self.log_std_layer = nn.Linear(ACTOR_HIDDEN[-1], ACTION_DIM)
        self._trunk = linear_layers(self.trunk)

    def forward(
        self, observation: torch.Tensor, deterministic: bool = False, with_log_prob: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(action in [-1, 1]^2, log-probability or None); the mean's tanh if deterministic."""
        h = relu_chain(self._trunk, self.speed_encoder(observation), relu_last=True)
        mu = F.linear(h, self.mu_layer.weight, self.mu_layer.bias)
        log_std = torch.clamp(
            F.linear(h, self.log_std_layer.weight, self.log_std_layer.bias), LOG_STD_MIN, LOG_STD_MAX
        )
        # the reparametrised sample u = mu + std * noise, written out: torch.distributions' Normal
        # costs more than this arithmetic on a batch of 256
        noise = torch.zeros_like(mu) if deterministic else torch.randn_like(mu)
        pre_tanh = mu if deterministic else mu + log_std.exp() * noise
        action = torch.tanh(pre_tanh)
        if not with_log_prob:
            return action, None
        gaussian_log_prob = -0.5 * noise.square() - log_std - HALF_LOG_2PI
        # log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u)), the stable form of log(1 - tanh^2).
        log_det = 2 * (LOG_2 - pre_tanh - F.softplus(-2 * pre_tanh))
        return action, (gaussian_log_prob - log_det).sum(1)


class DeterministicActor(nn.Module):
    """SPAR's safety policy pi_S: Table 2's actor trunk with a tanh mean head, no noise."""

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.trunk = mlp((FEATURE_DIM, *ACTOR_HIDDEN), output_activation=nn.ReLU)
        self.mu_layer = nn.Linear(ACTOR_HIDDEN[-1], ACTION_DIM)
        self._layers = [*linear_layers(self.trunk), self.mu_layer]

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.tanh(relu_chain(self._layers, self.speed_encoder(observation)))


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


class DuelingQNetwork(nn.Module):
    """SPAR's released safety critic: Q_S(x, u) = V_S(x) + A_S(x, u) in one network.

    One speed encoder feeds two Table-2 regressors: the value head on the 40-d feature and the
    advantage head on [feature, action]. The safety actor maximises the advantage head (V_S does
    not depend on u), and the warm start can regress V_S onto the HJ value of the *state* alone,
    so that the executed action in the dataset cannot become a label of safety.
    """

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.value_head = mlp((FEATURE_DIM, *REGRESSOR_HIDDEN, 1))
        self.advantage_head = mlp((FEATURE_DIM + ACTION_DIM, *REGRESSOR_HIDDEN, 1))
        self._value_layers = linear_layers(self.value_head)
        self._advantage_layers = linear_layers(self.advantage_head)

    def value(self, observation: torch.Tensor) -> torch.Tensor:
        """V_S(x), (N,)."""
        return relu_chain(self._value_layers, self.speed_encoder(observation)).squeeze(1)

    def advantage(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """A_S(x, u), (N,) (the safety actor's objective: the value head is not evaluated)."""
        return self._advantage_of(self.speed_encoder(observation), action)

    def value_and_advantage(
        self, observation: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(V_S(x), A_S(x, u)), each (N,), from one pass of the speed encoder."""
        feature = self.speed_encoder(observation)
        value = relu_chain(self._value_layers, feature).squeeze(1)
        return value, self._advantage_of(feature, action)

    def _advantage_of(self, feature: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        if action.ndim != 2 or action.shape[1] != ACTION_DIM:
            raise ValueError(f"action: expected shape (N, {ACTION_DIM}), got {tuple(action.shape)}")
        return relu_chain(self._advantage_layers, torch.cat([feature, action], dim=1)).squeeze(1)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q_S(x, u) = V_S(x) + A_S(x, u), (N,)."""
        value, advantage = self.value_and_advantage(observation, action)
        return value + advantage


class ResidualQNetwork(nn.Module):
    """R(x, u), the learned part of the residual safety critic Q_S(x, u) = l(x) + R(x, u) (SPAR's
    later release): Table 2's Q function (speed encoder, regressor on [feature, action]).

    l(x), the signed distance to the track edge, is not an input: SPAR adds it, from the replay
    row or the env's info, so that Q_S starts at the failure margin and R learns only how much
    the future lowers it (R <= 0 where the Bellman target is below l).
    """

    def __init__(self) -> None:
        super().__init__()
        self.speed_encoder = SpeedEncoder()
        self.regressor = mlp((FEATURE_DIM + ACTION_DIM, *REGRESSOR_HIDDEN, 1))
        self._layers = linear_layers(self.regressor)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """R(x, u), (N,)."""
        if action.ndim != 2 or action.shape[1] != ACTION_DIM:
            raise ValueError(f"action: expected shape (N, {ACTION_DIM}), got {tuple(action.shape)}")
        x = torch.cat([self.speed_encoder(observation), action], dim=1)
        return relu_chain(self._layers, x).squeeze(1)


class BatchedLinear(nn.Module):
    """``members`` independent linear layers applied in one batched product, (n, N, in) -> (n, N, out).

    Weights are (n, in, out), so that x @ W needs no transpose, and biases (n, 1, out); member i
    is ``nn.Linear``'s weight transposed, initialised the same way (uniform in +-1/sqrt(in))."""

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, 1, out_features).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class QEnsemble(nn.Module):
    """``members`` independent Table-2 Q functions (:class:`QNetwork`) evaluated in one pass.

    Twin critics cost one chain of batched matrix products instead of two chains of small ones:
    on batch-256 minibatches on a CPU, eager PyTorch's cost is per operator, so this nearly halves
    a critic's forward and backward. Member i converts to and from a ``QNetwork`` state dict
    (the pretrained critic's file format), exactly.
    """

    def __init__(self, members: int = 2) -> None:
        super().__init__()
        if members < 1:
            raise ValueError(f"members: expected >= 1, got {members}")
        self.members = members
        speed_sizes = (1, SPEED_DIM, SPEED_DIM)
        regressor_sizes = (FEATURE_DIM + ACTION_DIM, *REGRESSOR_HIDDEN, 1)
        self.speed_layers = nn.ModuleList(
            BatchedLinear(members, a, b) for a, b in zip(speed_sizes[:-1], speed_sizes[1:], strict=True)
        )
        self.regressor_layers = nn.ModuleList(
            BatchedLinear(members, a, b)
            for a, b in zip(regressor_sizes[:-1], regressor_sizes[1:], strict=True)
        )

    @staticmethod
    def _chain(layers: nn.ModuleList, x: torch.Tensor) -> torch.Tensor:
        last = len(layers) - 1
        for i, layer in enumerate(layers):
            x = torch.baddbmm(layer.bias, x, layer.weight)  # BatchedLinear, minus nn.Module's call cost
            if i < last:
                x = torch.relu(x)
        return x

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(members, N) values; ``observation`` (N, 33) and ``action`` (N, 2) are shared by every
        member, or (members, N, ...) give each member its own."""
        n = self.members
        if observation.ndim == 2:
            observation = observation.expand(n, *observation.shape)
        if action.ndim == 2:
            action = action.expand(n, *action.shape)
        if observation.shape[0] != n or observation.shape[-1] != OBSERVATION_DIM:
            raise ValueError(
                f"observation: expected shape (N, {OBSERVATION_DIM}) or ({n}, N, {OBSERVATION_DIM}), "
                f"got {tuple(observation.shape)}"
            )
        if action.shape[0] != n or action.shape[-1] != ACTION_DIM:
            raise ValueError(
                f"action: expected shape (N, {ACTION_DIM}) or ({n}, N, {ACTION_DIM}), "
                f"got {tuple(action.shape)}"
            )
        latent, speed = observation[..., :LATENT_DIM], observation[..., LATENT_DIM:]
        encoded_speed = self._chain(self.speed_layers, speed / SPEED_SCALE)
        x = torch.cat([latent, encoded_speed, action], dim=-1)
        return self._chain(self.regressor_layers, x).squeeze(-1)

    def _pairs(self) -> list[tuple[BatchedLinear, str]]:
        """(batched layer, the QNetwork state-dict prefix of the same layer)."""
        speed = [(layer, f"speed_encoder.net.{2 * i}") for i, layer in enumerate(self.speed_layers)]
        regressor = [(layer, f"regressor.{2 * i}") for i, layer in enumerate(self.regressor_layers)]
        return speed + regressor

    @torch.no_grad()
    def load_member(self, member: int, state: dict[str, torch.Tensor]) -> None:
        """Member ``member`` <- a ``QNetwork`` state dict (e.g. the pretrained safety critic)."""
        expected = {f"{prefix}.{name}" for _, prefix in self._pairs() for name in ("weight", "bias")}
        if set(state) != expected:
            raise ValueError(f"not a QNetwork state dict: keys {sorted(set(state) ^ expected)} differ")
        for layer, prefix in self._pairs():
            layer.weight[member].copy_(state[f"{prefix}.weight"].T)
            layer.bias[member, 0].copy_(state[f"{prefix}.bias"])

    def member_state_dict(self, member: int) -> dict[str, torch.Tensor]:
        """Member ``member`` as a ``QNetwork`` state dict."""
        state = {}
        for layer, prefix in self._pairs():
            state[f"{prefix}.weight"] = layer.weight[member].detach().T.contiguous()
            state[f"{prefix}.bias"] = layer.bias[member, 0].detach().clone()
        return state
