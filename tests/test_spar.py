"""SPAR (Algorithm 1): the safety Bellman target, the gamma schedule, intervention, gradients."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from hjspar.agents import SPAR, SPARConfig
from hjspar.agents.sac import optimizer_step
from hjspar.agents.spar import safety_bellman_target, safety_gamma
from hjspar.nn import OBSERVATION_DIM
from hjspar.training.config import SAFESAC_PENALTY, SPAR_PENALTY
from hjspar.training.replay import ReplayBuffer


def _batch(done_every: int = 3, size: int = 64, seed: int = 0):
    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(size, OBSERVATION_DIM, 2, seed=seed)
    for i in range(size):
        buffer.add(
            rng.normal(size=OBSERVATION_DIM),
            rng.uniform(-1, 1, 2),
            1.0,
            rng.normal(size=OBSERVATION_DIM),
            i % done_every == 0,
            rng.uniform(-2, 8),
            0.0,
        )
    return buffer.sample(size)


def test_safety_target_is_l_at_episode_ends_and_never_above_l() -> None:
    torch.manual_seed(0)
    l = torch.randn(1000) * 3
    next_value = torch.randn(1000) * 5
    done = (torch.rand(1000) < 0.3).float()
    for gamma in (0.0, 0.85, 0.9775, 0.999):
        y = safety_bellman_target(l, next_value, done, gamma)
        torch.testing.assert_close(y[done > 0], l[done > 0])
        assert torch.all(y <= l + 1e-6)
        expected = (1 - gamma) * l + gamma * torch.minimum(l, next_value)
        torch.testing.assert_close(y[done == 0], expected[done == 0])
    spar = SPAR()
    batch = _batch()
    y = spar.safety_target(batch, 0.9)
    torch.testing.assert_close(y[batch.done > 0], batch.l[batch.done > 0])
    assert torch.all(y <= batch.l + 1e-6)


def test_gamma_schedule_as_released() -> None:
    assert safety_gamma(0, 250_000) == pytest.approx(0.85)
    assert safety_gamma(250_000, 250_000) == pytest.approx(1 - 0.15**2)  # 0.9775
    assert safety_gamma(999, 250_000) == safety_gamma(0, 250_000)  # stepped every 1,000 steps
    assert safety_gamma(1000, 250_000) == pytest.approx(1 - 0.15 ** (1 + 1 / 250))
    assert safety_gamma(10**9, 250_000) == pytest.approx(0.9775)  # held after K
    spar = SPAR(SPARConfig(gamma_schedule="fixed", fixed_gamma=0.95))
    assert spar.gamma(123_456) == 0.95


def test_safety_policy_gradient_reaches_only_the_safety_actor() -> None:
    """SPAR steps both actors in one backward pass: it must equal two separate steps (the SAC
    actor's, then the safety actor's alone), and leave every critic as it was."""
    torch.manual_seed(0)
    spar = SPAR()
    separate = copy.deepcopy(spar)
    batch = _batch()
    critics = [p.clone() for p in spar.critics.parameters()]
    before = [p.clone() for p in spar.safety_actor.parameters()]
    torch.manual_seed(1)  # the same policy noise in both
    spar.update_actors(batch)

    torch.manual_seed(1)
    sac_loss, _ = separate.performance.actor_loss(batch)
    optimizer_step(
        [separate.performance.actor_optimizer], sac_loss, list(separate.performance.actor.parameters())
    )
    safety_loss = -separate.safety_q(batch.obs, separate.safety_actor(batch.obs)).mean()
    optimizer_step([separate.safety_actor_optimizer], safety_loss, list(separate.safety_actor.parameters()))
    for fused, alone in (
        (spar.performance.actor, separate.performance.actor),
        (spar.safety_actor, separate.safety_actor),
    ):
        for p, q in zip(fused.parameters(), alone.parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-6, atol=1e-7)
    after = list(spar.critics.parameters())
    for b, p in zip(critics, after, strict=True):
        torch.testing.assert_close(p, b, rtol=0, atol=0)
        assert not p.grad.any() and p.requires_grad  # no gradient ever reached the critics
    assert any(not torch.equal(b, p) for b, p in zip(before, spar.safety_actor.parameters(), strict=True))


def test_safety_critic_step_moves_towards_the_target() -> None:
    torch.manual_seed(0)
    spar = SPAR()
    batch = _batch()
    target = spar.safety_target(batch, 0.85)
    before = torch.mean((spar.safety_q(batch.obs, batch.action) - target) ** 2).item()
    for _ in range(30):
        logs = spar.update_critics(batch, 0.85)  # the targets stay as they are
    torch.testing.assert_close(logs["safety_target"], target.mean())
    after = torch.mean((spar.safety_q(batch.obs, batch.action) - target) ** 2).item()
    assert after < before
    twin = SPAR(SPARConfig(clipped_double_q=True))
    assert twin.critics.members == 4 and twin.safety_members == slice(2, 4)
    losses = twin.update(batch, 0)
    assert losses["safety_gamma"] == pytest.approx(0.85) and np.isfinite(losses["safety_critic_loss"])


def _constant_critic(spar: SPAR, value: float, action_gain: float = 0.0) -> None:
    """Q_S(x, u) = value + action_gain * u_accel (the last layer only)."""
    with torch.no_grad():
        for p in spar.critics.parameters():
            p[spar.safety_members].zero_()
        spar.critics.regressor_layers[-1].bias[spar.safety_members].fill_(value)


def test_intervention_tests() -> None:
    spar = SPAR(SPARConfig(margin=3.0))
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    obs[-1] = 10.0  # rolling at 10 m/s: above the creep speed
    action = np.array([0.5, 0.5], np.float32)
    _constant_critic(spar, 5.0)
    applied, intervened, value = spar.decide(obs, action)
    assert not intervened and value == pytest.approx(5.0)
    np.testing.assert_array_equal(applied, action)
    _constant_critic(spar, 3.0)  # Q_S(x, pi_S(x)) <= eps intervenes, at equality too
    applied, intervened, _ = spar.decide(obs, action)
    assert intervened
    _, safe = spar.safety_value(obs)
    np.testing.assert_allclose(applied, safe)
    algorithm1 = SPAR(SPARConfig(margin=3.0, intervention_test="performance_action"))
    _constant_critic(algorithm1, 3.0)  # Algorithm 1's strict Q_S(x, u) < eps does not
    assert not algorithm1.decide(obs, action)[1]
    _constant_critic(algorithm1, 2.9)
    assert algorithm1.decide(obs, action)[1]
    with pytest.raises(ValueError, match="intervention_test"):
        SPARConfig(intervention_test="always")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="margin: expected a finite"):
        SPARConfig(margin=float("nan"))  # NaN would never intervene


def test_an_intervention_at_rest_creeps_instead_of_braking() -> None:
    obs = np.zeros(OBSERVATION_DIM, np.float32)  # speed 0
    action = np.array([0.5, 0.5], np.float32)
    for creep_speed, expected_min in ((2.0, 0.3), (0.0, -1.0)):
        spar = SPAR(SPARConfig(margin=3.0, creep_speed=creep_speed, creep_accel=0.3))
        _constant_critic(spar, 1.0)
        applied, intervened, _ = spar.decide(obs, action)
        _, safe = spar.safety_value(obs)
        assert intervened and applied[0] == pytest.approx(safe[0])  # the safety actor's steering
        assert applied[1] == pytest.approx(max(float(safe[1]), expected_min))


def test_penalties_before_an_intervention() -> None:
    assert SPAR_PENALTY(0.0) == -3.0 and SPAR_PENALTY(7.0) == -6.0 and SPAR_PENALTY(40.0) == -15.0
    assert SAFESAC_PENALTY(2.0) == -3.0 and SAFESAC_PENALTY(8.0) == -15.0 and SAFESAC_PENALTY(40.0) == -25.0


def test_checkpoint_state_round_trip() -> None:
    torch.manual_seed(0)
    spar = SPAR()
    spar.update(_batch(), 10)
    other = SPAR()
    other.load_state_dict(spar.state_dict())
    obs = np.random.default_rng(1).normal(size=OBSERVATION_DIM).astype(np.float32)
    assert other.safety_value(obs)[0] == pytest.approx(spar.safety_value(obs)[0])
    np.testing.assert_allclose(
        other.performance.act_features(obs, True), spar.performance.act_features(obs, True)
    )
