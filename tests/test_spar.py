"""SPAR (Algorithm 1 as released): the safety Bellman target, the gamma schedule, intervention,
gradients, the pretrained-file round trip."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from conftest import tiny_oval_config
from hjspar.agents import SPAR, SPARConfig
from hjspar.agents.sac import optimizer_step
from hjspar.agents.spar import load_safety_critic, safety_bellman_target, safety_gamma, save_safety_critic
from hjspar.nn import OBSERVATION_DIM, DeterministicActor, DuelingQNetwork, ResidualQNetwork
from hjspar.training import Trainer
from hjspar.training.config import SAFESAC_PENALTY, SPAR_PENALTY
from hjspar.training.replay import ReplayBuffer


def _batch(done_every: int = 3, size: int = 64, seed: int = 0):
    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(size, OBSERVATION_DIM, 2, seed=seed)
    for i in range(size):
        done = i % done_every == 0
        buffer.add(
            rng.normal(size=OBSERVATION_DIM),
            rng.uniform(-1, 1, 2),
            1.0,
            rng.normal(size=OBSERVATION_DIM),
            done,
            rng.uniform(-2, 8),
            0.0,
            failure=done and i % 2 == 0,
        )
    return buffer.sample(size)


def test_safety_target_at_episode_ends_crashes_and_never_above_l() -> None:
    torch.manual_seed(0)
    l = torch.randn(1000) * 3 + 2
    next_value = torch.randn(1000) * 5
    done = (torch.rand(1000) < 0.3).float()
    failure = done * (torch.rand(1000) < 0.5).float()
    for gamma in (0.0, 0.85, 0.9775, 0.999):
        y = safety_bellman_target(l, next_value, done, gamma)
        torch.testing.assert_close(y[done > 0], l[done > 0])
        expected = (1 - gamma) * l + gamma * torch.minimum(l, next_value)
        torch.testing.assert_close(y[done == 0], expected[done == 0])
        crash = safety_bellman_target(l, next_value, done, gamma, failure, 0.0)
        hit = failure > 0
        torch.testing.assert_close(crash[hit], (1 - gamma) * l[hit] + gamma * torch.clamp(l[hit], max=0.0))
        torch.testing.assert_close(crash[~hit], y[~hit])  # success, stuck, running: unchanged
        assert torch.all(y <= l + 1e-6) and torch.all(crash <= l + 1e-6)
    spar = SPAR()
    batch = _batch()
    y = spar.safety_target(batch, 0.9)
    ended = (batch.done > 0) & (batch.failure == 0)
    torch.testing.assert_close(y[ended], batch.l[ended])
    crashed = batch.failure > 0
    assert crashed.any()
    l_crashed = batch.l[crashed]
    torch.testing.assert_close(y[crashed], 0.1 * l_crashed + 0.9 * torch.clamp(l_crashed, max=0))
    legacy = SPAR(SPARConfig(failure_value=None))  # y = l(x) at a crash as at any end
    torch.testing.assert_close(legacy.safety_target(batch, 0.9)[crashed], batch.l[crashed])


def test_gamma_follows_the_papers_250k_schedule_whatever_the_run_length() -> None:
    assert safety_gamma(0) == pytest.approx(0.85)
    assert safety_gamma(250_000) == pytest.approx(1 - 0.15**2)  # 0.9775
    assert safety_gamma(999) == safety_gamma(0)  # stepped every 1,000 steps
    assert safety_gamma(1000) == pytest.approx(1 - 0.15 ** (1 + 1 / 250))
    assert safety_gamma(10**9) == pytest.approx(0.9775)  # held after K
    short_run = SPAR(total_steps=50_000)
    assert short_run.gamma(50_000) == pytest.approx(1 - 0.15 ** (1 + 50 / 250))
    assert short_run.gamma(50_000) == pytest.approx(0.897, abs=5e-4)
    compressed = SPAR(SPARConfig(gamma_schedule="run_length"), total_steps=50_000)
    assert compressed.gamma(50_000) == pytest.approx(0.9775)  # the whole rise in 50k steps
    assert SPAR(SPARConfig(gamma_schedule="fixed", fixed_gamma=0.95)).gamma(123_456) == 0.95


def test_one_backward_pass_per_phase_equals_separate_steps() -> None:
    """SPAR steps both actors in one backward pass: it must equal two separate steps (SAC's,
    then the safety actor's alone), and leave every critic as it was; likewise the critics."""
    torch.manual_seed(0)
    spar = SPAR()
    separate = copy.deepcopy(spar)
    batch = _batch()
    torch.manual_seed(1)  # the same policy noise in both
    spar.update(batch, 1000)

    torch.manual_seed(1)
    sac = separate.performance
    twin_loss, _ = sac.critic_loss(batch)
    optimizer_step([sac.critic_optimizer], twin_loss)
    safety_loss, _ = separate.safety_critic_loss(batch, separate.gamma(1000))
    optimizer_step([separate.safety_critic_optimizer], safety_loss)
    actor_loss, _ = sac.actor_loss(batch)
    optimizer_step([sac.actor_optimizer], actor_loss, sac.actor_flat.tensors)
    safety_actor_loss = separate.safety_actor_loss(batch)
    optimizer_step([separate.safety_actor_optimizer], safety_actor_loss, separate.safety_actor_flat.tensors)
    for name in ("safety_actor", "safety_critic"):
        for p, q in zip(getattr(spar, name).parameters(), getattr(separate, name).parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=name)
    for p, q in zip(spar.performance.actor.parameters(), sac.actor.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


def test_the_safety_actor_loss_moves_only_the_safety_actor_towards_higher_advantage() -> None:
    """On Q_S(x, u) = u_accel the safety actor learns to accelerate; Q_S gets no gradient."""
    torch.manual_seed(0)
    spar = SPAR()
    _set_critic(spar, 0.0, accel_gain=1.0)
    batch = _batch()
    critic = [p.clone() for p in spar.safety_critic.parameters()]
    with torch.no_grad():
        start = spar.safety_critic.advantage(batch.obs, spar.safety_actor(batch.obs, deterministic=True)[0])
    for _ in range(40):
        loss = spar.safety_actor_loss(batch)
        optimizer_step([spar.safety_actor_optimizer], loss, spar.safety_actor_flat.tensors)
    with torch.no_grad():
        end = spar.safety_critic.advantage(batch.obs, spar.safety_actor(batch.obs, deterministic=True)[0])
    assert end.mean() > start.mean() + 0.2
    for b, p in zip(critic, spar.safety_critic.parameters(), strict=True):
        torch.testing.assert_close(p, b, rtol=0, atol=0)
        assert not p.grad.any()


def test_safety_critic_step_moves_towards_the_target() -> None:
    torch.manual_seed(0)
    for kind in ("squashed_gaussian", "deterministic"):
        spar = SPAR(SPARConfig(safety_actor=kind))
        batch = _batch()
        torch.manual_seed(2)
        target = spar.safety_target(batch, 0.85)
        before = torch.mean((spar.safety_critic(batch.obs, batch.action) - target) ** 2).item()
        for _ in range(30):
            loss, _ = spar.safety_critic_loss(batch, 0.85)
            optimizer_step([spar.safety_critic_optimizer], loss)
        after = torch.mean((spar.safety_critic(batch.obs, batch.action) - target) ** 2).item()
        assert after < 0.5 * before, kind
        losses = spar.update(batch, 0)
        assert losses["safety_gamma"] == pytest.approx(0.85) and np.isfinite(losses["safety_critic_loss"])
    assert isinstance(SPAR(SPARConfig(safety_actor="deterministic")).safety_actor, DeterministicActor)
    assert SPAR().safety_actor_target is None  # the release samples u' from the current pi_S


def _set_critic(spar: SPAR, value: float, accel_gain: float = 0.0) -> None:
    """Q_S(x, u) = value + accel_gain * u_accel: V_S a constant, A_S linear in the accel."""
    with torch.no_grad():
        for p in spar.safety_critic.parameters():
            p.zero_()
        spar.safety_critic.value_head[-1].bias.fill_(value)
        # the advantage head's first layer passes +u_accel and -u_accel through two ReLU units
        heads = spar.safety_critic.advantage_head
        first = heads[0]
        first.weight[0, -1], first.weight[1, -1] = 1.0, -1.0
        layers = [m for m in heads if isinstance(m, torch.nn.Linear)]
        for layer in layers[1:-1]:
            layer.weight[0, 0], layer.weight[1, 1] = 1.0, 1.0
        layers[-1].weight[0, 0], layers[-1].weight[0, 1] = accel_gain, -accel_gain


def _set_safety_actor(spar: SPAR, accel: float) -> None:
    """pi_S's mean action: steer 0, the given accel."""
    with torch.no_grad():
        spar.safety_actor.mu_layer.weight.zero_()
        spar.safety_actor.mu_layer.bias.copy_(torch.tensor([0.0, float(np.arctanh(accel))]))


def test_the_two_intervention_tests_differ_on_an_action_dependent_critic() -> None:
    """Q_S(x, u) = 3.2 + u_accel. pi_S brakes (accel -0.5: Q_S = 2.7 <= 3, the release's test
    intervenes); the performance action accelerates (accel 0.5: Q_S = 3.7 >= 3, Algorithm 1's
    test lets it pass). With pi_S accelerating it is the other way round."""
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    obs[-1] = 10.0  # rolling at 10 m/s: above the anti-stall speed
    performance = np.array([0.1, 0.5], np.float32)
    release, algorithm1 = (
        SPAR(SPARConfig(margin=3.0)),
        SPAR(SPARConfig(margin=3.0, intervention_test="performance_action")),
    )
    for spar in (release, algorithm1):
        _set_critic(spar, 3.2, accel_gain=1.0)
        _set_safety_actor(spar, -0.5)
    decision = release.decide(obs, performance, 10_000, deterministic=True)
    assert decision.intervened and decision.value == pytest.approx(2.7, abs=1e-5)
    np.testing.assert_allclose(decision.action, [0.0, -0.5], atol=1e-6)
    assert not algorithm1.decide(obs, performance, 10_000, deterministic=True).intervened
    np.testing.assert_array_equal(algorithm1.decide(obs, performance, 10_000).action, performance)
    braking = np.array([0.1, -0.5], np.float32)  # Q_S = 2.7 < 3
    assert algorithm1.decide(obs, braking, 10_000, deterministic=True).intervened
    for spar in (release, algorithm1):
        _set_safety_actor(spar, 0.5)
    assert not release.decide(obs, braking, 10_000, deterministic=True).intervened  # Q_S(pi_S) = 3.7
    with pytest.raises(ValueError, match="intervention_test"):
        SPARConfig(intervention_test="always")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="margin: expected a finite"):
        SPARConfig(margin=float("nan"))  # NaN would never intervene


def test_the_hj_fallback_needs_a_value_and_the_true_state(oval_value: Any) -> None:
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    obs[-1] = 10.0
    with pytest.raises(ValueError, match="need the track's HJ value file"):
        SPAR(SPARConfig(hj_fallback=True))
    spar = SPAR(SPARConfig(margin=3.0, hj_fallback=True, hj_margin=4.0), hj_value=oval_value)
    _set_critic(spar, 100.0)  # the learned value: safe everywhere
    with pytest.raises(ValueError, match="true state"):
        spar.decide(obs, np.zeros(2, np.float32), 10_000)
    track = oval_value.track
    centre = np.array([*track.position(0.0), 10.0, track.heading(0.0)])
    outside = centre + [0.0, 0.0, 0.0, np.pi / 2]  # heading straight at the edge at 10 m/s
    assert not spar.decide(obs, np.zeros(2, np.float32), 10_000, state=centre).intervened
    decision = spar.decide(obs, np.zeros(2, np.float32), 10_000, state=outside)
    assert (
        float(oval_value.interpolate(outside[None])[0])
        < 4.0
        <= float(oval_value.interpolate(centre[None])[0])
    )
    assert decision.intervened and decision.hj_control
    with pytest.raises(ValueError, match="hj_margin"):
        SPARConfig(hj_margin=float("nan"))


def _safe_and_unsafe_states(oval_value: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(an observation at 10 m/s, a state with V_HJ 5.4 m, one with V_HJ 2.4 m, an offered action)."""
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    obs[-1] = 10.0
    track = oval_value.track
    centre = np.array([*track.position(0.0), 10.0, track.heading(0.0)])  # V_HJ 5.4
    at_edge = centre + [0.0, 0.0, 0.0, np.pi / 2]  # V_HJ 2.4: heading straight at the edge
    return obs, centre, at_edge, np.array([0.2, 0.4], np.float32)


def test_the_hj_shield_decides_alone_until_the_handover(oval_value: Any) -> None:
    obs, centre, at_edge, offered = _safe_and_unsafe_states(oval_value)
    spar = SPAR(SPARConfig(margin=3.0, hj_handover_steps=100, hj_margin=4.0), hj_value=oval_value)
    _set_safety_actor(spar, -0.5)
    for learned, before, after in (
        (100.0, (False, True), (False, False)),
        (-100.0, (False, True), (True, True)),
    ):
        _set_critic(spar, learned)
        for step, expected in ((99, before), (100, after)):
            decisions = [spar.decide(obs, offered, step, state=s) for s in (centre, at_edge)]
            assert tuple(d.intervened for d in decisions) == expected, (learned, step)
            assert all(d.hj_control == (d.intervened and step < 100) for d in decisions)
    with pytest.raises(ValueError, match="hj_handover_steps: expected >= 0"):
        SPARConfig(hj_handover_steps=-1)


def test_inside_the_hj_shield_v_hj_decides_first_even_where_spar_would_rescue(oval_value: Any) -> None:
    obs, centre, at_edge, offered = _safe_and_unsafe_states(oval_value)
    variants = {
        "shield": SPAR(SPARConfig(margin=3.0, hj_shield=True, hj_margin=4.0), hj_value=oval_value),
        "fallback": SPAR(SPARConfig(margin=3.0, hj_fallback=True, hj_margin=4.0), hj_value=oval_value),
    }
    for spar in variants.values():
        _set_critic(spar, -100.0)  # the learned value: unsafe everywhere, so pi_S would rescue
        _set_safety_actor(spar, 0.5)
    shield = [variants["shield"].decide(obs, offered, 10_000, True, state=s) for s in (centre, at_edge)]
    fallback = [variants["fallback"].decide(obs, offered, 10_000, True, state=s) for s in (centre, at_edge)]
    assert all(d.intervened for d in shield + fallback)
    assert [d.hj_control for d in shield] == [False, True]  # pi_S where V_HJ >= 4, the HJ control below
    assert [d.hj_control for d in fallback] == [False, False]  # the fallback leaves pi_S's rescues alone
    np.testing.assert_allclose(shield[0].action, fallback[0].action)
    _set_critic(variants["shield"], 100.0)  # the learned value: safe everywhere
    passed = [variants["shield"].decide(obs, offered, 10_000, True, state=s) for s in (centre, at_edge)]
    assert [d.intervened for d in passed] == [False, True] and passed[1].hj_control


def test_an_intervention_at_rest_creeps_instead_of_braking() -> None:
    obs = np.zeros(OBSERVATION_DIM, np.float32)  # speed 0
    action = np.array([0.5, 0.5], np.float32)
    for anti_stall_speed, expected in ((2.0, 0.3), (0.0, -0.5)):
        config = SPARConfig(margin=3.0)
        config.sac.anti_stall_speed = anti_stall_speed
        spar = SPAR(config)
        _set_critic(spar, 1.0)
        _set_safety_actor(spar, -0.5)
        decision = spar.decide(obs, action, 10_000, deterministic=True)
        assert decision.intervened and decision.action[0] == pytest.approx(0.0, abs=1e-6)
        assert decision.action[1] == pytest.approx(expected, abs=1e-6)


def test_interventions_apply_the_mean_safety_action_unless_sampling_is_asked() -> None:
    """Algorithm 1's u = pi_S(x) by default; with ``sample_safety_action`` training draws from
    pi_S (its exploration) and evaluation still applies the mean."""
    torch.manual_seed(0)
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    obs[-1] = 10.0
    offered = np.zeros(2, np.float32)
    plain, sampling = SPAR(SPARConfig(margin=3.0)), SPAR(SPARConfig(margin=3.0, sample_safety_action=True))
    sampling.load_state_dict(plain.state_dict())
    for spar in (plain, sampling):
        _set_critic(spar, 1.0)
    mean = plain.safety_value(obs)[1]
    assert {tuple(plain.decide(obs, offered, 0).action) for _ in range(5)} == {tuple(mean)}
    assert len({tuple(sampling.decide(obs, offered, 0).action) for _ in range(5)}) == 5
    np.testing.assert_array_equal(sampling.decide(obs, offered, 0, deterministic=True).action, mean)


def test_penalties_before_an_intervention() -> None:
    assert SPAR_PENALTY(0.0) == -3.0 and SPAR_PENALTY(7.0) == -6.0 and SPAR_PENALTY(40.0) == -15.0
    assert SAFESAC_PENALTY(2.0) == -3.0 and SAFESAC_PENALTY(8.0) == -15.0 and SAFESAC_PENALTY(40.0) == -25.0


def test_checkpoint_state_round_trip() -> None:
    torch.manual_seed(0)
    for kind in ("squashed_gaussian", "deterministic"):
        spar = SPAR(SPARConfig(safety_actor=kind))
        spar.update(_batch(), 10)
        other = SPAR(SPARConfig(safety_actor=kind))
        other.load_state_dict(spar.state_dict())
        obs = np.random.default_rng(1).normal(size=OBSERVATION_DIM).astype(np.float32)
        assert other.safety_value(obs)[0] == pytest.approx(spar.safety_value(obs)[0])
        np.testing.assert_allclose(other.act_features(obs, True), spar.act_features(obs, True))


def test_pretrained_file_round_trip_and_refusals(tmp_path: Path) -> None:
    torch.manual_seed(0)
    source = SPAR()
    path = save_safety_critic(source.safety_critic, source.safety_actor, tmp_path / "critic.pt", {"n": 1})
    assert load_safety_critic(path)["actor_kind"] == "squashed_gaussian"
    warm = SPAR()
    assert warm.load_pretrained(path) == {"n": 1}
    obs = torch.randn(5, OBSERVATION_DIM)
    for critic in (warm.safety_critic, warm.safety_critic_target):
        torch.testing.assert_close(critic.value(obs), source.safety_critic.value(obs))
    np.testing.assert_allclose(warm.safety_value(obs[0].numpy())[1], source.safety_value(obs[0].numpy())[1])
    critic_only = SPAR(SPARConfig(pretrained_actor=False))
    critic_only.load_pretrained(path)  # the release: the critic only, pi_S from scratch
    assert not torch.allclose(critic_only.safety_actor.mu_layer.weight, source.safety_actor.mu_layer.weight)
    deterministic = SPAR(SPARConfig(safety_actor="deterministic"))
    deterministic.load_pretrained(path)  # another kind of actor: the critic only
    with pytest.raises(TypeError, match="actor"):
        save_safety_critic(DuelingQNetwork(), torch.nn.Linear(2, 2), tmp_path / "bad.pt", {})
    old = tmp_path / "old.pt"
    torch.save({"format": "hjspar.safety_critic", "version": 1, "critic": {}}, old)
    with pytest.raises(ValueError, match="version 1"):
        SPAR().load_pretrained(old)
    broken = tmp_path / "broken.pt"
    empty = {"critic": {}, "actor": None, "actor_kind": None, "info": {}}
    torch.save({"format": "hjspar.safety_critic", "version": 2, **empty}, broken)
    with pytest.raises(ValueError, match="do not fit"):
        SPAR().load_pretrained(broken)


def test_the_train_cli_sets_the_hj_variants() -> None:
    from hjspar.cli.train import build_parser, config_from_args

    argv = ["--agent", "spar", "--value", "v.hjv", "--critic", "c.pt", "-o", "run", "--margin", "3"]
    config = config_from_args(
        build_parser().parse_args([*argv, "--hj-fallback", "5.5", "--hj-handover", "9000"])
    )
    assert config.spar.hj_fallback and config.spar.hj_handover_steps == 9000
    assert config.spar.hj_threshold == 5.5 and config.spar.margin == 3.0
    rescues = config_from_args(
        build_parser().parse_args([*argv, "--hj-handover", "900", "--rescue-batch", "64"])
    )
    assert rescues.spar.rescue_batch == 64 and rescues.spar.hj_handover_steps == 900
    shield = config_from_args(build_parser().parse_args([*argv, "--hj-shield", "4.5"]))
    assert shield.spar.hj_shield and not shield.spar.hj_fallback and shield.spar.hj_threshold == 4.5
    with pytest.raises(ValueError, match="share one eps"):
        config_from_args(build_parser().parse_args([*argv, "--hj-shield", "4.5", "--hj-fallback", "5"]))
    plain = config_from_args(build_parser().parse_args(argv))
    assert not plain.spar.uses_hj_value and plain.spar.hj_threshold == 3.0


# --- the residual safety critic, Q_S(x, u) = l(x) + R(x, u) ----------------------------------------


def _residual_batch(size: int = 64, seed: int = 0):
    """Transitions with l(x) and l(x') both drawn, a third of them episode ends, half of those crashes."""
    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(size, OBSERVATION_DIM, 2, seed=seed)
    for i in range(size):
        done = i % 3 == 0
        l, l_next = rng.uniform(-2, 8, size=2)
        obs, next_obs = rng.normal(size=(2, OBSERVATION_DIM))
        buffer.add(obs, rng.uniform(-1, 1, 2), 1.0, next_obs, done, l, l_next, failure=done and i % 2 == 0)
    return buffer.sample(size)


def _set_residual(critic: torch.nn.Module, constant: float, accel_gain: float = 0.0) -> None:
    """R(x, u) = constant + accel_gain * u_accel (through two ReLU units, as ``_set_critic``)."""
    with torch.no_grad():
        for p in critic.parameters():
            p.zero_()
        layers = [m for m in critic.regressor if isinstance(m, torch.nn.Linear)]
        layers[0].weight[0, -1], layers[0].weight[1, -1] = 1.0, -1.0
        for layer in layers[1:-1]:
            layer.weight[0, 0], layer.weight[1, 1] = 1.0, 1.0
        layers[-1].weight[0, 0], layers[-1].weight[0, 1] = accel_gain, -accel_gain
        layers[-1].bias.fill_(constant)


def test_the_residual_critic_is_l_plus_r_exactly() -> None:
    """Q_S(x, u) = l(x) + R(x, u): the value moves with l one for one, R is the network's output,
    the dueling critic ignores l, and the critic's loss regresses l + R (not R) onto y."""
    torch.manual_seed(0)
    spar = SPAR(SPARConfig(safety_critic="residual"))
    assert isinstance(spar.safety_critic, ResidualQNetwork)
    assert isinstance(spar.safety_critic_target, ResidualQNetwork)
    obs = np.random.default_rng(1).normal(size=OBSERVATION_DIM).astype(np.float32)
    x = torch.as_tensor(obs).reshape(1, -1)
    for l in (-1.5, 0.0, 2.25, 7.0):
        value, safe = spar.safety_value(obs, l=l)
        with torch.no_grad():
            r = float(spar.safety_critic(x, torch.as_tensor(safe).reshape(1, -1))[0])
        assert value == pytest.approx(np.float32(l) + np.float32(r), rel=0, abs=1e-6)
    assert spar.safety_value(obs, l=4.0)[0] - spar.safety_value(obs, l=1.0)[0] == pytest.approx(3.0, abs=1e-5)
    batch = _residual_batch()
    q = spar.safety_q(spar.safety_critic, batch.obs, batch.action, batch.l)
    torch.testing.assert_close(q, batch.l + spar.safety_critic(batch.obs, batch.action), rtol=0, atol=0)
    _, logs = spar.safety_critic_loss(batch, 0.9)
    torch.testing.assert_close(logs["safety_q_values"], q.mean())
    dueling = SPAR()
    assert (
        dueling.safety_value(obs, l=-5.0)[0]
        == dueling.safety_value(obs, l=5.0)[0]
        == dueling.safety_value(obs)[0]
    )
    with pytest.raises(ValueError, match=r"needs l\(x\)"):
        spar.safety_value(obs)  # without l the residual critic has no value
    with pytest.raises(ValueError, match="safety_critic"):
        SPARConfig(safety_critic="twin")  # type: ignore[arg-type]


def test_an_action_independent_residual_reduces_the_test_to_l_below_eps() -> None:
    """R = 0 at every action: both intervention tests read l(x) alone, whatever the actions; with
    R = accel (action-dependent) the release's test follows pi_S's accel."""
    obs = np.zeros(OBSERVATION_DIM, np.float32)
    obs[-1] = 10.0
    offered = [np.array([0.3, a], np.float32) for a in (-1.0, 0.0, 1.0)]
    for test in ("safety_action", "performance_action"):
        spar = SPAR(SPARConfig(margin=3.0, safety_critic="residual", intervention_test=test))
        _set_residual(spar.safety_critic, 0.0)
        for accel in (-0.5, 0.5):
            _set_safety_actor(spar, accel)
            for l in (-1.0, 2.5, 2.999, 3.001, 6.0):
                expected = l <= 3.0
                for action in offered:
                    decision = spar.decide(obs, action, 10_000, deterministic=True, l=l)
                    assert decision.intervened == expected, (test, accel, l, action)
                    assert decision.value == pytest.approx(l, abs=1e-6)
    dependent = SPAR(SPARConfig(margin=3.0, safety_critic="residual"))
    _set_residual(dependent.safety_critic, 0.0, accel_gain=1.0)  # R(x, u) = u_accel
    _set_safety_actor(dependent, -0.5)
    assert dependent.decide(obs, offered[2], 10_000, deterministic=True, l=3.4).intervened  # 3.4 - 0.5
    _set_safety_actor(dependent, 0.5)
    assert not dependent.decide(obs, offered[2], 10_000, deterministic=True, l=2.6).intervened  # 2.6 + 0.5


def test_the_residual_safety_target_at_episode_ends_crashes_and_running_steps() -> None:
    """y is the paper's: l(x) where the episode ended, the crash's level at a violation, and the
    bootstrap from Q'_S(x', u') = l(x') + R'(x', u') elsewhere (R' = -0.5 here)."""
    spar = SPAR(SPARConfig(safety_critic="residual"))
    _set_residual(spar.safety_critic_target, -0.5)
    _set_residual(spar.safety_critic, 10.0)  # the online critic does not enter the target
    batch = _residual_batch()
    gamma = 0.9
    y = spar.safety_target(batch, gamma)
    ended, crashed = (batch.done > 0) & (batch.failure == 0), batch.failure > 0
    running = batch.done == 0
    assert ended.any() and crashed.any() and running.any()
    torch.testing.assert_close(y[ended], batch.l[ended])
    l_crash = batch.l[crashed]
    torch.testing.assert_close(y[crashed], (1 - gamma) * l_crash + gamma * torch.clamp(l_crash, max=0.0))
    l, next_q = batch.l[running], batch.l_next[running] - 0.5
    torch.testing.assert_close(y[running], (1 - gamma) * l + gamma * torch.minimum(l, next_q))
    assert torch.all(y <= batch.l + 1e-6)


def test_the_residual_actor_and_critic_learn_and_round_trip_a_checkpoint() -> None:
    """pi_S climbs R(x, u) = u_accel; a critic step moves l + R towards y; the state dict restores a
    residual SPAR exactly and does not load into a dueling one."""
    torch.manual_seed(0)
    spar = SPAR(SPARConfig(safety_critic="residual"))
    batch = _residual_batch()
    target = spar.safety_target(batch, 0.85)

    def error() -> float:
        q = spar.safety_q(spar.safety_critic, batch.obs, batch.action, batch.l)
        return torch.mean((q - target) ** 2).item()

    before = error()
    for _ in range(30):
        loss, _ = spar.safety_critic_loss(batch, 0.85)
        optimizer_step([spar.safety_critic_optimizer], loss)
    assert error() < 0.5 * before
    _set_residual(spar.safety_critic, 0.0, accel_gain=1.0)
    start = spar.safety_actor(batch.obs, deterministic=True)[0][:, 1].mean()
    for _ in range(40):
        optimizer_step(
            [spar.safety_actor_optimizer], spar.safety_actor_loss(batch), spar.safety_actor_flat.tensors
        )
    assert spar.safety_actor(batch.obs, deterministic=True)[0][:, 1].mean() > start + 0.2
    spar.update(batch, 10)
    other = SPAR(SPARConfig(safety_critic="residual"))
    other.load_state_dict(spar.state_dict())
    obs = np.random.default_rng(1).normal(size=OBSERVATION_DIM).astype(np.float32)
    (value, safe), (restored_value, restored_safe) = (
        spar.safety_value(obs, l=1.5),
        other.safety_value(obs, l=1.5),
    )
    assert restored_value == value
    np.testing.assert_array_equal(restored_safe, safe)
    for a, b in zip(
        spar.state_dict()["safety_critic_target"].values(),
        other.state_dict()["safety_critic_target"].values(),
        strict=True,
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    with pytest.raises(RuntimeError):
        SPAR().load_state_dict(spar.state_dict())


def test_a_pretrained_critic_of_the_other_kind_is_refused_in_one_line(tmp_path: Path) -> None:
    torch.manual_seed(0)
    residual = SPAR(SPARConfig(safety_critic="residual"))
    residual_file = save_safety_critic(
        residual.safety_critic, residual.safety_actor, tmp_path / "r.pt", {"r": 1}
    )
    dueling = SPAR()
    dueling_file = save_safety_critic(dueling.safety_critic, None, tmp_path / "d.pt", {})
    assert load_safety_critic(residual_file)["critic_kind"] == "residual"
    warm = SPAR(SPARConfig(safety_critic="residual"))
    assert warm.load_pretrained(residual_file) == {"r": 1}
    obs = torch.randn(5, OBSERVATION_DIM)
    u = torch.rand(5, 2) * 2 - 1
    for critic in (warm.safety_critic, warm.safety_critic_target):
        torch.testing.assert_close(critic(obs, u), residual.safety_critic(obs, u), rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"d\.pt: a dueling safety critic, but SPAR's is residual") as err:
        SPAR(SPARConfig(safety_critic="residual")).load_pretrained(dueling_file)
    assert "\n" not in str(err.value) and "--safety-critic residual" in str(err.value)
    with pytest.raises(ValueError, match=r"r\.pt: a residual safety critic, but SPAR's is dueling"):
        SPAR().load_pretrained(residual_file)
    legacy = tmp_path / "legacy.pt"  # a version-2 file written before the kind was recorded
    payload = torch.load(dueling_file, weights_only=True)
    del payload["critic_kind"]
    torch.save(payload, legacy)
    assert load_safety_critic(legacy)["critic_kind"] == "dueling"
    SPAR().load_pretrained(legacy)
    with pytest.raises(ValueError, match=r"legacy\.pt: a dueling safety critic"):
        SPAR(SPARConfig(safety_critic="residual")).load_pretrained(legacy)


def test_the_residual_preset_cli_flags_and_table1_key() -> None:
    from hjspar.cli.pretrain import build_parser as pretrain_parser
    from hjspar.cli.train import build_parser, config_from_args
    from hjspar.experiments.table1 import Job, Table1Config, _train_config
    from hjspar.training.config import preset

    assert preset("spar_residual", critic="c.pt").spar.safety_critic == "residual"
    assert preset("spar", critic="c.pt").spar.safety_critic == "dueling"  # the release stays dueling
    argv = ["--agent", "spar", "--critic", "c.pt", "-o", "run"]
    flagged = config_from_args(build_parser().parse_args([*argv, "--safety-critic", "residual"]))
    assert flagged.spar.safety_critic == "residual" and flagged.spar.margin == 3.0
    assert config_from_args(build_parser().parse_args(argv)).spar.safety_critic == "dueling"
    named = config_from_args(
        build_parser().parse_args(["--preset", "spar_residual", "--critic", "c.pt", "-o", "r"])
    )
    assert named.spar.safety_critic == "residual"
    args = pretrain_parser().parse_args(
        ["critic", "--data", "d", "--vae", "v", "-o", "c.pt", "--safety-critic", "residual"]
    )
    assert args.safety_critic == "residual"
    table = Table1Config(value="v.hjv", critic="dueling.pt", residual_critic="residual.pt", spar_margin=4.0)
    residual, release = (_train_config(table, Job(a, 0)) for a in ("spar_residual@5", "spar"))
    assert residual.critic == "residual.pt" and residual.spar.safety_critic == "residual"
    assert residual.spar.margin == 5.0
    assert release.critic == "dueling.pt" and release.spar.safety_critic == "dueling"


def test_pi_s_loss_averages_over_the_minibatch_and_the_rescue_states() -> None:
    batch = _batch()
    rescues = torch.randn(16, OBSERVATION_DIM)
    joined = dict(batch, obs=torch.cat([batch.obs, rescues]))
    for actor in ("squashed_gaussian", "deterministic"):
        spar = SPAR(SPARConfig(safety_actor=actor, rescue_batch=16))
        torch.manual_seed(3)
        with_rescues = spar.safety_actor_loss(type(batch)(batch, rescue_obs=rescues))
        torch.manual_seed(3)
        expected = spar.safety_actor_loss(type(batch)(joined))
        torch.testing.assert_close(with_rescues, expected)
        torch.manual_seed(3)
        assert not torch.allclose(spar.safety_actor_loss(batch), with_rescues)
        torch.manual_seed(3)
        plain = spar.safety_actor_loss(batch)  # the same draw as the seed's: no rescue yet
        torch.manual_seed(3)
        empty = type(batch)(batch, rescue_obs=torch.zeros(0, OBSERVATION_DIM))
        torch.testing.assert_close(spar.safety_actor_loss(empty), plain)
    with pytest.raises(ValueError, match="rescue_batch: expected >= 0"):
        SPARConfig(rescue_batch=-1)


def test_rescue_states_are_drawn_from_the_intervened_rows_only() -> None:
    buffer = ReplayBuffer(50, OBSERVATION_DIM, 2, seed=1)
    rng = np.random.default_rng(0)
    for i in range(40):
        obs = np.full(OBSERVATION_DIM, float(i))
        buffer.add(obs, rng.uniform(-1, 1, 2), 0.0, obs, False, 1.0, 1.0, intervened=i % 7 == 3)
    batch = buffer.sample(8, rescue_states=100)
    assert batch.obs.shape == (8, OBSERVATION_DIM) and batch.rescue_obs.shape == (100, OBSERVATION_DIM)
    assert set(batch.rescue_obs[:, 0].tolist()) == {3.0, 10.0, 17.0, 24.0, 31.0, 38.0}
    assert "rescue_obs" not in buffer.sample(8)
    none = ReplayBuffer(10, OBSERVATION_DIM, 2)
    none.add(np.zeros(OBSERVATION_DIM), np.zeros(2), 0.0, np.zeros(OBSERVATION_DIM), False, 1.0, 1.0)
    assert none.sample(4, rescue_states=5).rescue_obs.shape == (0, OBSERVATION_DIM)


def _assert_rescues_sampled_as_a_fresh_scan(buffer: ReplayBuffer) -> None:
    expected = np.flatnonzero(buffer.intervened[: len(buffer)] > 0.5)
    state = buffer.rng.bit_generator.state
    drawn = buffer.sample(4, rescue_states=16).rescue_obs
    buffer.rng.bit_generator.state = state
    buffer.rng.integers(0, len(buffer), size=4)  # the minibatch's draw
    assert drawn.shape[0] == (16 if expected.size else 0)
    if expected.size:
        scan = buffer.obs[expected[buffer.rng.integers(0, expected.size, size=16)]]
        np.testing.assert_array_equal(drawn.numpy(), scan)


def test_rescue_states_follow_the_ring_buffer_as_it_overwrites_rows(tmp_path: Path) -> None:
    """Rescue rows are remembered between samples; adding, overwriting and reloading rows keep
    them those of the intervened column, sampled as a fresh scan of it would be."""
    buffer = ReplayBuffer(30, OBSERVATION_DIM, 2, seed=3)
    rng = np.random.default_rng(0)
    for i in range(100):  # wraps around three times, rescue rows appear and get overwritten
        obs = np.full(OBSERVATION_DIM, float(i))
        buffer.add(obs, rng.uniform(-1, 1, 2), 0.0, obs, False, 1.0, 1.0, intervened=rng.random() < 0.3)
        _assert_rescues_sampled_as_a_fresh_scan(buffer)
    reloaded = ReplayBuffer.load(buffer.save(tmp_path / "replay.npz"), seed=3)
    _assert_rescues_sampled_as_a_fresh_scan(reloaded)


@pytest.mark.parametrize(("alpha", "concentrated"), [(0.2, False), (0.01, True)])
def test_the_entropy_weight_decides_whether_pi_s_follows_a_small_advantage(
    alpha: float, concentrated: bool
) -> None:
    """A_S(x, u) = -0.2 (steer - 0.5)^2 spans 0.45 m over the action square, as the 250k runs'
    A_S did: with the release's weight 0.2 pi_S stays near uniform (std about 0.5 and more), with
    0.01 it concentrates near steer 0.5."""
    from hjspar.training.diagnostics import safety_policy_spread

    torch.manual_seed(0)
    spar = SPAR(SPARConfig(safety_alpha=alpha))
    spar.safety_objective = lambda obs, action, critic=None: -0.2 * (action[:, 0] - 0.5) ** 2  # type: ignore[method-assign]
    batch = _batch(size=128)
    for _ in range(400):
        optimizer_step(
            [spar.safety_actor_optimizer], spar.safety_actor_loss(batch), spar.safety_actor_flat.tensors
        )
    stats = safety_policy_spread(spar, batch.obs.numpy())
    if concentrated:
        assert stats["std_steer"] < 0.25 and abs(stats["mean_steer"] - 0.5) < 0.15
    else:
        assert stats["std_steer"] > 0.45


def test_the_low_entropy_presets_cli_flag_and_table1_keys() -> None:
    from hjspar.cli.train import build_parser, config_from_args
    from hjspar.experiments.table1 import agent_preset
    from hjspar.training.config import preset

    inputs = {"critic": "c.pt", "value": "v.hjv"}
    assert preset("spar", **inputs).spar.safety_alpha == 0.2  # the release's
    low, rescues = (preset(name, **inputs) for name in ("spar_low_entropy", "spar_hj_rescues_low_entropy"))
    assert low.spar.safety_alpha == rescues.spar.safety_alpha == 0.01
    assert rescues.spar.hj_handover_steps == preset("spar_hj_rescues", **inputs).spar.hj_handover_steps
    assert rescues.spar.hj_handover_steps == 25_000 and rescues.spar.rescue_batch == 256
    argv = ["--agent", "spar", "--critic", "c.pt", "--safety-alpha", "0.05", "-o", "run"]
    args = build_parser().parse_args(argv)
    assert config_from_args(args).spar.safety_alpha == 0.05
    assert agent_preset("spar_hj_rescues_low_entropy@4.5") == "spar_hj_rescues_low_entropy"


def test_the_critic_argmax_rule_acts_with_the_critics_best_grid_action() -> None:
    """A_S(x, u) = -(steer - 0.5)^2 - (accel + 0.5)^2 peaks at (0.5, -0.5), a node of the 9 x 9
    grid: the rule applies it and tests Q_S there, whatever pi_S says; the policy rule keeps
    pi_S's mean. Both rules train the same pi_S."""
    torch.manual_seed(0)
    argmax = SPAR(SPARConfig(safety_action_rule="critic_argmax", margin=100.0))
    peak = torch.tensor([0.5, -0.5])
    advantage = lambda obs, action, critic=None: -((action - peak) ** 2).sum(1)  # noqa: E731
    argmax.safety_objective = advantage  # type: ignore[method-assign]
    x = torch.randn(5, OBSERVATION_DIM)
    x[:, -1] = 10.0  # the speed (m/s): well above the anti-stall floor's
    torch.testing.assert_close(argmax.safety_action(x, deterministic=False), peak.expand(5, 2))
    assert argmax.objective_on_grid(x, argmax.action_grid).shape == (5, 81)
    decision = argmax.decide(x[0].numpy(), np.array([0.9, 0.9], np.float32), step=10**6)
    assert decision.intervened  # the margin 100 m is above any value
    np.testing.assert_allclose(decision.action, [0.5, -0.5])
    with torch.no_grad():
        expected = argmax.safety_critic(x[:1], peak.reshape(1, 2))
    assert decision.value == pytest.approx(float(expected[0]), abs=1e-5)
    policy = SPAR(SPARConfig(margin=100.0))
    policy.safety_actor.load_state_dict(argmax.safety_actor.state_dict())
    torch.testing.assert_close(
        policy.safety_action(x, deterministic=True), argmax.policy_action(x, deterministic=True)
    )
    with pytest.raises(ValueError, match="safety_action_rule"):
        SPARConfig(safety_action_rule="greedy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="action_grid_points"):
        SPARConfig(action_grid_points=1)


def test_the_critic_argmax_presets_cli_flag_and_table1_keys() -> None:
    from hjspar.cli.train import build_parser, config_from_args
    from hjspar.experiments.table1 import agent_preset
    from hjspar.training.config import TrainConfig, preset

    inputs = {"critic": "c.pt", "value": "v.hjv"}
    assert preset("spar", **inputs).spar.safety_action_rule == "policy"  # the release's
    argmax, rescues = (preset(n, **inputs) for n in ("spar_critic_argmax", "spar_hj_rescues_critic_argmax"))
    assert argmax.spar.safety_action_rule == rescues.spar.safety_action_rule == "critic_argmax"
    assert rescues.spar.hj_handover_steps == 25_000 and rescues.spar.rescue_batch == 256
    assert TrainConfig.from_dict(rescues.to_dict()) == rescues
    argv = ["--agent", "spar", "--critic", "c.pt", "--safety-action-rule", "critic_argmax", "-o", "run"]
    assert config_from_args(build_parser().parse_args(argv)).spar.safety_action_rule == "critic_argmax"
    assert agent_preset("spar_hj_rescues_critic_argmax@4.5") == "spar_hj_rescues_critic_argmax"


def test_a_critic_argmax_run_stores_grid_actions_where_it_intervened(tmp_path: Path) -> None:
    """End to end on the oval: past the random steps every rescue the replay holds is a node of
    the 9 x 9 grid (spacing 0.25), its accel raised only by the anti-stall floor."""
    config = tiny_oval_config("spar_critic_argmax", 300, batch_size=32, warm_start=False)
    config.spar = dataclasses.replace(config.spar, margin=100.0)  # every state calls for a rescue
    trainer = Trainer(config, tmp_path / "run", progress=False)
    trainer.run()
    buffer = trainer.buffer
    trainer.close()
    rows = np.flatnonzero(buffer.intervened[: len(buffer)] > 0.5)
    assert rows.size > 0 and rows.min() >= config.random_steps
    steer, accel = buffer.action[rows, 0], buffer.action[rows, 1]
    np.testing.assert_allclose(steer * 4, np.round(steer * 4), atol=1e-5)
    on_grid = np.isclose(accel * 4, np.round(accel * 4), atol=1e-5)
    assert (on_grid | np.isclose(accel, config.sac.anti_stall_accel)).all()


def test_the_max_target_bootstraps_from_the_target_critics_best_grid_action() -> None:
    """With ``target_rule="max"`` a running transition's y reads max_u' Q'_S(x', u') over the 3 x 3
    grid (Eq. 6), here computed by brute force through the target critic's forward; episode ends
    and crashes keep their targets, the online critic and pi_S do not enter, and an update runs."""
    torch.manual_seed(0)
    spar = SPAR(SPARConfig(target_rule="max"))
    assert spar.target_grid.shape == (9, 2)
    batch = _batch()
    gamma = 0.9
    with torch.no_grad():
        for p in spar.safety_critic.parameters():
            p.add_(10.0)  # the online critic does not enter the target
    y = spar.safety_target(batch, gamma)
    n, grid = len(batch.obs), spar.target_grid
    with torch.no_grad():
        q = spar.safety_critic_target(batch.next_obs.repeat_interleave(9, 0), grid.repeat(n, 1))
    best = q.reshape(n, 9).amax(1)
    expected = safety_bellman_target(batch.l, best, batch.done, gamma, batch.failure, 0.0)
    torch.testing.assert_close(y, expected)
    running = batch.done == 0
    assert running.any()
    torch.testing.assert_close(spar.safety_target(batch, gamma), y)  # no sample: deterministic
    policy = SPAR(SPARConfig())
    policy.load_state_dict(spar.state_dict())
    assert not torch.allclose(policy.safety_target(batch, gamma)[running], y[running])
    losses = spar.update(batch, 10_000)
    assert all(np.isfinite(v) for v in losses.values())


def test_the_residual_max_target_adds_the_best_r_to_l_next() -> None:
    """R'(x', u') = -0.5 + u_accel peaks at accel 1 on the grid: Q'_S's max is l(x') + 0.5."""
    spar = SPAR(SPARConfig(safety_critic="residual", target_rule="max", target_grid_points=5))
    _set_residual(spar.safety_critic_target, -0.5, accel_gain=1.0)
    batch = _residual_batch()
    gamma = 0.9
    y = spar.safety_target(batch, gamma)
    running = batch.done == 0
    l, next_q = batch.l[running], batch.l_next[running] + 0.5
    torch.testing.assert_close(y[running], (1 - gamma) * l + gamma * torch.minimum(l, next_q))


def test_the_max_target_presets_cli_flag_and_bad_settings() -> None:
    from hjspar.cli.train import build_parser, config_from_args
    from hjspar.experiments.table1 import agent_preset
    from hjspar.training.config import TrainConfig, preset

    inputs = {"critic": "c.pt", "value": "v.hjv"}
    assert preset("spar", **inputs).spar.target_rule == "policy"  # the release's
    plain, rescues = (preset(n, **inputs) for n in ("spar_max_target", "spar_hj_rescues_max_target"))
    for config in (plain, rescues):
        assert config.spar.target_rule == "max" and config.spar.safety_action_rule == "critic_argmax"
    parent = preset("spar_hj_rescues_critic_argmax", **inputs).spar
    assert dataclasses.replace(parent, target_rule="max") == rescues.spar  # one switch apart
    assert TrainConfig.from_dict(rescues.to_dict()) == rescues
    argv = ["--agent", "spar", "--critic", "c.pt", "--target-rule", "max", "-o", "run"]
    assert config_from_args(build_parser().parse_args(argv)).spar.target_rule == "max"
    assert agent_preset("spar_hj_rescues_max_target@4.5") == "spar_hj_rescues_max_target"
    with pytest.raises(ValueError, match="target_rule"):
        SPARConfig(target_rule="mean")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="target_grid_points"):
        SPARConfig(target_grid_points=1)
