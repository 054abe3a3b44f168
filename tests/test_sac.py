"""SAC: action clipping, target updates, and that the critic learns a known return."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hjspar.agents import SAC, SACConfig
from hjspar.agents.sac import LEARNER_ACCEL_MIN, clip_learner_action
from hjspar.nn import OBSERVATION_DIM, QNetwork
from hjspar.nn.flat import polyak_update
from hjspar.training.replay import ReplayBuffer


def test_learner_accel_clipped_as_released() -> None:
    out = clip_learner_action(np.array([-1.0, -1.0]))
    np.testing.assert_allclose(out, [-1.0, LEARNER_ACCEL_MIN])
    np.testing.assert_allclose(clip_learner_action(np.array([0.5, -1.0]), clip_accel=False), [0.5, -1.0])
    torch.manual_seed(0)
    sac = SAC()
    rng = np.random.default_rng(0)
    observations = rng.normal(size=(50, OBSERVATION_DIM)).astype(np.float32)
    observations[:, -1] = 10.0  # rolling: the anti-stall floor does not apply
    actions = np.array([sac.act_features(obs) for obs in observations])
    assert actions[:, 1].min() >= LEARNER_ACCEL_MIN and np.abs(actions).max() <= 1
    assert actions.dtype == np.float32


def test_polyak_update() -> None:
    online, target = QNetwork(), QNetwork()
    before = [p.clone() for p in target.parameters()]
    polyak_update(online, target, 0.25)
    for b, o, t in zip(before, online.parameters(), target.parameters(), strict=True):
        torch.testing.assert_close(t, 0.75 * b + 0.25 * o)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="tau"):
        SACConfig(tau=0.0)
    with pytest.raises(ValueError, match="gamma"):
        SACConfig(gamma=1.0)
    with pytest.raises(ValueError, match="lr"):
        SACConfig(lr=-1.0)
    with pytest.raises(ValueError, match="anti_stall.accel"):
        SACConfig(anti_stall_accel=1.5)


def test_anti_stall_floors_the_learners_accel_only_when_nearly_stopped() -> None:
    """The release's rule: below 2 m/s the normalised accel is at least 0.3, whatever the actor
    says; above it the action passes; speed 0 disables the rule."""
    torch.manual_seed(0)
    sac = SAC()
    with torch.no_grad():  # an actor that always brakes as hard as the clip allows
        sac.actor.mu_layer.weight.zero_()
        sac.actor.mu_layer.bias.copy_(torch.tensor([0.0, -5.0]))
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    for speed, expected in ((0.0, 0.3), (1.9, 0.3), (2.0, LEARNER_ACCEL_MIN), (15.0, LEARNER_ACCEL_MIN)):
        obs[-1] = speed
        assert sac.act_features(obs, deterministic=True)[1] == pytest.approx(expected), speed
    off = SAC(SACConfig(anti_stall_speed=0.0))
    off.actor.load_state_dict(sac.actor.state_dict())
    obs[-1] = 0.0
    assert off.act_features(obs, deterministic=True)[1] == pytest.approx(LEARNER_ACCEL_MIN)


def test_critic_learns_terminal_reward_and_alpha_tunes() -> None:
    """With done = 1 everywhere the target is the reward: Q must fit r = obs[0]."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(512, OBSERVATION_DIM, 2, seed=0)
    for _ in range(512):
        obs = rng.normal(size=OBSERVATION_DIM).astype(np.float32)
        buffer.add(obs, rng.uniform(-1, 1, 2), float(obs[0]), obs, True, 1.0, 1.0)
    sac = SAC(SACConfig(lr=3e-3, batch_size=128, autotune_alpha=True))
    first = sac.update(buffer.sample(128))
    for _ in range(150):
        last = sac.update(buffer.sample(128))
    assert last["qf1_loss"] < 0.3 * first["qf1_loss"]
    assert last["alpha"] != pytest.approx(0.2)  # tuned away from its initial value
    state = sac.state_dict()
    other = SAC(SACConfig(autotune_alpha=True))
    other.load_state_dict(state)
    obs = torch.randn(4, OBSERVATION_DIM)
    torch.testing.assert_close(other.critic(obs, torch.zeros(4, 2)), sac.critic(obs, torch.zeros(4, 2)))
    assert other.alpha == pytest.approx(sac.alpha)


def test_act_needs_a_feature_extractor() -> None:
    with pytest.raises(ValueError, match="feature extractor"):
        SAC().act({"image": np.zeros((144, 192, 3), np.uint8), "speed": np.zeros(1)}, {})
