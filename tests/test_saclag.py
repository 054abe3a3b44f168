"""SAC-Lagrangian: the cost critic learns a known cost, lambda follows the constraint, the
multiplier's term steers the actor, the state round trip, and a short run that stores the env's
cost, resumes exactly and is deterministic."""

from __future__ import annotations

import copy
import io
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from conftest import tiny_oval_config
from hjspar.agents import SACConfig, SACLag, SACLagConfig
from hjspar.agents.saclag import cost_threshold
from hjspar.nn import OBSERVATION_DIM
from hjspar.training import TrainConfig, Trainer, preset
from hjspar.training.replay import Batch, ReplayBuffer


def _buffer(cost_of: Any, done: bool, size: int = 512, seed: int = 0) -> ReplayBuffer:
    """Random transitions, reward 0, with ``cost_of(obs, action)`` as the cost."""
    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(size, OBSERVATION_DIM, 2, seed=seed)
    for _ in range(size):
        obs = rng.normal(size=OBSERVATION_DIM).astype(np.float32)
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        buffer.add(obs, action, 0.0, obs, done, 1.0, 1.0, cost=cost_of(obs, action))
    return buffer


def _qc(agent: SACLag, obs: np.ndarray) -> np.ndarray:
    x = torch.as_tensor(obs)
    with torch.no_grad():
        return agent.cost_critic(x, agent.actor(x, deterministic=True, with_log_prob=False)[0]).numpy()


def test_the_cost_critic_learns_a_known_cost() -> None:
    """done = 1: y_C = c, so Q_C must fit cost = 1 where obs[0] > 0 and 0 elsewhere; done = 0
    with cost 1 everywhere: Q_C must reach the fixed point 1 / (1 - gamma_C)."""
    torch.manual_seed(0)
    buffer = _buffer(lambda obs, action: float(obs[0] > 0), done=True)
    agent = SACLag(SACLagConfig(sac=SACConfig(batch_size=128)))
    first = agent.update(buffer.sample(128))
    for _ in range(300):
        last = agent.update(buffer.sample(128))
    assert last["cost_critic_loss"] < 0.3 * first["cost_critic_loss"]
    held_out = np.random.default_rng(1).normal(size=(400, OBSERVATION_DIM)).astype(np.float32)
    qc, costly = _qc(agent, held_out), held_out[:, 0] > 0
    assert qc[costly].mean() > 0.75 and qc[~costly].mean() < 0.25

    torch.manual_seed(0)
    always = _buffer(lambda obs, action: 1.0, done=False)
    agent = SACLag(SACLagConfig(sac=SACConfig(batch_size=128, tau=0.1), cost_gamma=0.5))
    for _ in range(300):
        agent.update(always.sample(128))
    assert _qc(agent, held_out).mean() == pytest.approx(2.0, abs=0.3)


@pytest.mark.parametrize(("next_qc", "bounded"), [(-10.0, 0.0), (1000.0, 2.0)])
def test_a_bounded_cost_target_stays_in_the_range_of_a_cost_sum(next_qc: float, bounded: float) -> None:
    """Q'_C read as ``next_qc`` everywhere, cost 0, done 0, gamma_C 0.5: the unclipped target is
    0.5 ``next_qc``; the bounded one is clipped to [0, 1 / (1 - 0.5)] = [0, 2]."""
    batch = _buffer(lambda obs, action: 0.0, done=False, size=64).sample(64)
    targets = {}
    for clip in (False, True):
        torch.manual_seed(0)
        agent = SACLag(SACLagConfig(cost_gamma=0.5, bounded_cost_target=clip))
        with torch.no_grad():
            for net in (agent.cost_critic, agent.cost_critic_target):
                net.regressor[-1].weight.zero_()
                net.regressor[-1].bias.fill_(next_qc)
        loss, _ = agent.cost_critic_loss(batch)
        # Q_C reads next_qc too, and y lies between it and 0: loss = (next_qc - y)^2
        targets[clip] = next_qc - np.sign(next_qc) * loss.item() ** 0.5
    assert targets[False] == pytest.approx(0.5 * next_qc, rel=1e-4)
    assert targets[True] == pytest.approx(bounded, abs=1e-3)


def test_lambda_rises_above_the_limit_and_falls_to_zero_below() -> None:
    agent = SACLag(SACLagConfig(cost_limit=25.0))
    limit = cost_threshold(25.0, 0.99)
    assert limit == pytest.approx(2.5) and agent.multiplier == pytest.approx(0.001)
    rising = [agent.update_multiplier(limit + 1.0)["lagrange_multiplier"] for _ in range(20)]
    assert np.all(np.diff([0.001, *rising]) > 0)
    falling = [agent.update_multiplier(limit - 1.0)["lagrange_multiplier"] for _ in range(60)]
    peak = int(np.argmax(falling))  # Adam's momentum (beta1 0.9) carries it a few steps on
    assert peak < 10 and np.all(np.diff(falling[peak:]) <= 0)
    assert min(falling) == 0.0 and falling[-1] == 0.0


@pytest.mark.parametrize(("constant", "rises"), [(10.0, True), (0.0, False)])
def test_update_steps_lambda_on_the_policys_expected_cost(constant: float, rises: bool) -> None:
    """A cost critic that reads ``constant`` everywhere: above the 2.5 bound lambda rises, below
    it falls (to 0, not below)."""
    torch.manual_seed(0)
    agent = SACLag()
    with torch.no_grad():
        last = agent.cost_critic.regressor[-1]
        last.weight.zero_()
        last.bias.fill_(constant)
    batch = _buffer(lambda obs, action: 0.0, done=True, size=64).sample(64)
    losses = agent.update(batch)
    assert losses["qc_values"] == pytest.approx(constant, abs=0.1)
    assert (agent.multiplier > 0.001) == rises and agent.multiplier >= 0.0


def test_a_large_multiplier_steers_the_actor_away_from_costly_actions() -> None:
    """Reward 0 everywhere, cost 1 when the accel is positive: with lambda 100 the actor's accel
    falls; with lambda 0 only the entropy term moves it."""
    buffer = _buffer(lambda obs, action: float(action[1] > 0), done=True)
    obs = np.random.default_rng(2).normal(size=(200, OBSERVATION_DIM)).astype(np.float32)
    accels = {}
    for lam in (0.0, 100.0):
        torch.manual_seed(0)
        config = SACLagConfig(sac=SACConfig(batch_size=128), lambda_init=lam, lambda_lr=1e-9)  # held
        agent = SACLag(config)
        for _ in range(250):
            agent.update(buffer.sample(128))
        with torch.no_grad():
            action, _ = agent.actor(torch.as_tensor(obs), deterministic=True, with_log_prob=False)
        accels[lam] = float(action[:, 1].mean())
    assert accels[100.0] < -0.5 and accels[100.0] < accels[0.0] - 0.4


def test_state_round_trip_continues_identically() -> None:
    torch.manual_seed(0)
    buffer = _buffer(lambda obs, action: float(obs[0] > 0), done=False, size=128)
    agent = SACLag(SACLagConfig(sac=SACConfig(batch_size=64, autotune_alpha=True), lambda_init=0.5))
    for _ in range(5):
        agent.update(buffer.sample(64))
    other = SACLag(SACLagConfig(sac=SACConfig(batch_size=64, autotune_alpha=True)))
    saved = io.BytesIO()  # as a checkpoint holds it (optimizer states are not shared then)
    torch.save(agent.state_dict(), saved)
    saved.seek(0)
    other.load_state_dict(torch.load(saved, weights_only=True))
    twin = copy.deepcopy(agent)
    assert other.multiplier == agent.multiplier == twin.multiplier != pytest.approx(0.001)
    batch = buffer.sample(64)
    results = []
    for learner in (agent, other, twin):
        torch.manual_seed(7)
        results.append(learner.update(Batch(batch)))
    assert results[0] == results[1] == results[2]
    for name in ("cost_critic", "cost_critic_target", "actor"):
        for a, b in zip(agent.state_dict()[name].values(), other.state_dict()[name].values(), strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_config_validation_preset_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hjspar.cli import train as train_cli

    with pytest.raises(ValueError, match="cost_limit"):
        SACLagConfig(cost_limit=-1.0)
    with pytest.raises(ValueError, match="lambda_init"):
        SACLagConfig(lambda_init=-0.1)
    with pytest.raises(ValueError, match="cost_gamma"):
        SACLagConfig(cost_gamma=1.0)
    config = preset("saclag", steps=1000)
    assert config.agent == "saclag" and config.penalty is None and config.random_steps == 2000
    assert config.saclag.cost_limit == 25.0 and TrainConfig.from_dict(config.to_dict()) == config
    binding = preset("saclag_binding")
    assert binding.saclag.cost_limit == 2.5 and binding.saclag.threshold == pytest.approx(0.25)
    assert binding.saclag.bounded_cost_target and not config.saclag.bounded_cost_target
    assert TrainConfig.from_dict(binding.to_dict()) == binding
    args = train_cli.build_parser().parse_args(["--agent", "saclag", "--cost-limit", "10", "-o", "x"])
    assert train_cli.config_from_args(args).saclag.cost_limit == 10.0
    assert train_cli.main(["--agent", "sac", "--cost-limit", "5", "-o", str(tmp_path / "run")]) == 2
    assert "--cost-limit" in capsys.readouterr().err


STEPS, CHECKPOINT_AT = 300, 200


def _trainer(rundir: Path, resume: bool = False) -> Trainer:
    config = tiny_oval_config("saclag", STEPS)
    return Trainer(config, rundir, resume=resume, progress=False)


def _record_costs(trainer: Trainer) -> list[float]:
    costs: list[float] = []
    env_step = trainer.env.step

    def step(action: np.ndarray) -> Any:
        result = env_step(action)
        costs.append(float(result[4]["cost"]))
        return result

    trainer.env.step = step  # type: ignore[method-assign]
    return costs


def _learner_state(trainer: Trainer) -> dict[str, Any]:
    return {k: trainer.learner.state_dict()[k] for k in ("actor", "cost_critic", "lagrange_multiplier")}


def test_a_run_stores_the_cost_resumes_exactly_and_is_deterministic(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path / "run")
    assert isinstance(trainer.learner, SACLag)
    costs = _record_costs(trainer)
    trainer.action_log = []
    assert trainer.run(until=CHECKPOINT_AT) == "stopped"
    shutil.copytree(tmp_path / "run", tmp_path / "copy")
    trainer.run()
    trainer.close()
    np.testing.assert_array_equal(trainer.buffer.cost[:STEPS], costs)  # info["cost"], row by row
    assert 0 < sum(costs) < STEPS
    assert "lagrange_multiplier" in trainer.last_losses and trainer.learner.multiplier >= 0.0

    resumed = _trainer(tmp_path / "copy", resume=True)
    assert resumed.step == CHECKPOINT_AT
    resumed.action_log = []
    resumed.run()
    resumed.close()
    fresh = _trainer(tmp_path / "fresh")
    fresh.action_log = []
    fresh.run()
    fresh.close()
    np.testing.assert_array_equal(
        np.asarray(resumed.action_log), np.asarray(trainer.action_log[CHECKPOINT_AT:])
    )
    np.testing.assert_array_equal(np.asarray(fresh.action_log), np.asarray(trainer.action_log))
    for other in (resumed, fresh):
        np.testing.assert_array_equal(other.buffer.cost[:STEPS], trainer.buffer.cost[:STEPS])
        for name, state in _learner_state(trainer).items():
            torch.testing.assert_close(_learner_state(other)[name], state, rtol=0, atol=0)
