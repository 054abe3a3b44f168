"""Appendix A: the safety Bellman target, the transitions, and a reduced learning run."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

import hjspar
from hjspar.experiments import appendix_a as study


def test_bellman_target_is_l_where_l_is_below_the_bootstrapped_value() -> None:
    margin = torch.tensor([-0.5, 0.0, 0.3, 0.7])
    next_value = torch.tensor([0.2, 0.5, 0.9, 0.7])  # all >= margin
    for gamma in (0.0, 0.5, 0.9, 0.999):
        torch.testing.assert_close(study.safety_bellman_target(margin, next_value, gamma), margin)


def test_bellman_target_mixes_l_and_the_bootstrapped_value_below_it() -> None:
    margin = torch.tensor([0.8, 0.1, -0.2])
    next_value = torch.tensor([0.2, -0.4, -1.0])  # all < margin
    gamma = 0.9
    expected = 0.1 * margin + 0.9 * next_value
    torch.testing.assert_close(study.safety_bellman_target(margin, next_value, gamma), expected)


def test_bellman_target_is_never_above_l() -> None:
    gen = torch.Generator().manual_seed(3)
    margin = torch.randn(10_000, generator=gen)
    next_value = 2.0 * torch.randn(10_000, generator=gen)
    for gamma in (0.5, 0.99):
        target = study.safety_bellman_target(margin, next_value, gamma)
        assert torch.all(target <= margin + 1e-6 * (1.0 + margin.abs()))  # float rounding
        assert torch.any(target < margin - 0.1)  # it does bind where V(x') < l(x)


def test_discount_schedule_halves_one_minus_gamma_and_caps() -> None:
    cfg = study.RunConfig(system="double_integrator", gamma_max=0.999)
    assert study.discount(0, cfg) == pytest.approx(0.9)
    assert study.discount(999, cfg) == pytest.approx(0.9)
    assert study.discount(1_000, cfg) == pytest.approx(0.95)
    assert study.discount(3_000, cfg) == pytest.approx(0.9875)
    assert study.discount(9_999, cfg) == pytest.approx(0.999)
    default = study.RunConfig(system="double_integrator")
    assert study.discount(2_999, default) == pytest.approx(0.975)
    assert study.discount(3_000, default) == pytest.approx(0.985)  # the default cap


def test_clipped_double_q_takes_the_minimum_of_the_members() -> None:
    torch.manual_seed(0)
    q = study.QEnsemble(2, in_dim=3, hidden=(8,), n_controls=2)
    x = torch.randn(5, 3)
    both = q(x)
    assert both.shape == (2, 5, 2)
    expected = torch.minimum(both[0], both[1]).max(dim=1).values
    torch.testing.assert_close(study.state_value(q, x), expected)


def test_the_bounded_head_never_exceeds_the_margin() -> None:
    torch.manual_seed(0)
    q = study.QEnsemble(2, in_dim=3, hidden=(8,), n_controls=3, bounded_by_margin=True)
    x, margin = torch.randn(50, 3), torch.randn(50)
    values = q(x, margin)
    assert values.shape == (2, 50, 3) and bool((values < margin[None, :, None]).all())
    assert bool((study.state_value(q, x, margin) < margin).all())
    with pytest.raises(ValueError, match="needs l"):
        q(x)
    assert study.RunConfig(system="dubins").bounded_by_margin is True
    assert study.RunConfig(system="double_integrator").bounded_by_margin is False
    # a run stored before the switch existed had the plain head
    old = study.RunConfig(system="dubins").to_dict()
    del old["bounded_by_margin"]
    assert study.RunConfig.from_dict(old).bounded_by_margin is False


def test_soft_update_moves_the_target_by_tau() -> None:
    torch.manual_seed(0)
    online, target = study.QEnsemble(1, 2, (4,), 2), study.QEnsemble(1, 2, (4,), 2)
    before = [p.clone() for p in target.parameters()]
    study.soft_update(target, online, 0.1)
    for b, t, o in zip(before, target.parameters(), online.parameters(), strict=True):
        torch.testing.assert_close(t, 0.9 * b + 0.1 * o)
    study.soft_update(target, online, 1.0)
    for t, o in zip(target.parameters(), online.parameters(), strict=True):
        torch.testing.assert_close(t, o)


def _rk4(dynamics: hjspar.dynamics.Dynamics, x: np.ndarray, u: np.ndarray, dt: float, n: int) -> np.ndarray:
    h = dt / n
    for _ in range(n):
        k1 = dynamics.f(x, u)
        k2 = dynamics.f(x + 0.5 * h * k1, u)
        k3 = dynamics.f(x + 0.5 * h * k2, u)
        k4 = dynamics.f(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("name", list(study.SYSTEMS))
def test_exact_step_matches_rk4_on_hjspar_dynamics(name: str) -> None:
    system = study.SYSTEMS[name]
    rng = np.random.default_rng(1)
    x = system.sample_states(rng, 200)
    u = np.asarray(system.controls)[rng.integers(len(system.controls), size=200)]
    exact = system.step(x, u, 0.05)
    reference = _rk4(system.dynamics, x, u[:, None], 0.05, 20)
    for k in system.periodic_dims:
        reference[:, k] = study.wrap_angle(reference[:, k])
    np.testing.assert_allclose(exact, reference, atol=1e-9)


def test_margin_is_measured_on_the_current_state() -> None:
    system = study.SYSTEMS["double_integrator"]
    cfg = study.RunConfig(system="double_integrator", buffer_size=500)
    rng = np.random.default_rng(0)
    buffer = study.collect_transitions(system, cfg, rng)
    states = study.SYSTEMS["double_integrator"].sample_states(np.random.default_rng(0), 500)
    np.testing.assert_allclose(buffer.margin.numpy(), 1.0 - np.abs(states[:, 0]), rtol=1e-6)


def test_config_rejects_bad_fields() -> None:
    with pytest.raises(ValueError, match="tau"):
        study.RunConfig(system="double_integrator", tau=0.0)
    with pytest.raises(ValueError, match="system"):
        study.RunConfig(system="pendulum")  # type: ignore[arg-type]
    assert study.RunConfig(system="dubins").hidden == (32, 32, 32)
    with pytest.raises(ValueError, match="average_rate"):
        study.RunConfig(system="dubins", average_rate=1.5)
    with pytest.raises(ValueError, match="residual_gradient"):
        study.RunConfig(system="dubins", tau=0.1, residual_gradient=True)


def test_stored_configs_without_later_fields_read_as_made() -> None:
    cfg = study.RunConfig(system="double_integrator", average_rate=0.0, target_update_every=1)
    old = {k: v for k, v in cfg.to_dict().items() if k not in study.FIELDS_ADDED_LATER}
    assert study.RunConfig.from_dict(old) == cfg


def test_layer_norm_normalises_every_hidden_layer_per_member() -> None:
    torch.manual_seed(0)
    q = study.QEnsemble(2, in_dim=3, hidden=(8, 6), n_controls=2, layer_norm=True)
    assert [tuple(g.shape) for g in q.norm_gains] == [(2, 1, 8), (2, 1, 6)]
    x = 5.0 * torch.randn(7, 3)
    with torch.no_grad():  # a scaled first layer changes nothing after the norm
        before = q(x)
        q.weights[0].mul_(10.0)
        q.biases[0].mul_(10.0)
        torch.testing.assert_close(q(x), before, rtol=1e-4, atol=1e-4)


@pytest.fixture(scope="module")
def double_integrator_evaluation() -> tuple[study.EvaluationSet, study.EvaluationSet]:
    system = study.SYSTEMS["double_integrator"]
    value = study.solve_ground_truth(system, (101, 101))
    return study.make_evaluation_sets(system, value, n_uniform=4_000, n_band=1_000)


def test_ground_truth_matches_the_analytic_double_integrator(
    double_integrator_evaluation: tuple[study.EvaluationSet, study.EvaluationSet],
) -> None:
    # Safe iff |x| <= 1 and the braking stop x + v|v| / 2 stays in [-1, 1].
    for evaluation, tolerance in zip(double_integrator_evaluation, (0.005, 0.05), strict=True):
        x, v = evaluation.states[:, 0], evaluation.states[:, 1]
        analytic = (np.abs(x) <= 1.0) & (np.abs(x + v * np.abs(v) / 2.0) <= 1.0)
        assert np.mean(analytic != evaluation.safe) < tolerance


def test_reduced_run_learns_the_double_integrator_safe_set(
    double_integrator_evaluation: tuple[study.EvaluationSet, study.EvaluationSet],
) -> None:
    torch.set_num_threads(1)
    cfg = study.RunConfig(system="double_integrator", seed=0, updates=3_000, gamma_halving_every=500)
    result = study.train(cfg, double_integrator_evaluation)
    assert result.updates[0] == 0 and result.updates[-1] == 3_000
    assert result.uniform_accuracy[0] < 0.8  # the untrained network is far off
    assert result.uniform_accuracy[-1] > 0.90


def test_study_resumes_from_stored_runs(
    tmp_path, double_integrator_evaluation: tuple[study.EvaluationSet, study.EvaluationSet]
) -> None:
    configs = study.study_configs(["double_integrator"], taus=[1.0], seeds=[0], updates=50)
    evaluation = {"double_integrator": double_integrator_evaluation}
    seen: list[bool] = []
    first = study.run_study(
        configs, evaluation, tmp_path, workers=1, on_done=lambda r, reused: seen.append(reused)
    )
    assert seen == [False, False] and len(list(tmp_path.glob("*.json"))) == 2
    again = study.run_study(
        configs, evaluation, tmp_path, workers=1, on_done=lambda r, reused: seen.append(reused)
    )
    assert seen[2:] == [True, True]
    assert [r.uniform_accuracy for r in again] == [r.uniform_accuracy for r in first]
    # A stored run of another config is not reused.
    longer = [dataclasses.replace(c, updates=60) for c in configs[:1]]
    rerun = study.run_study(
        longer, evaluation, tmp_path, workers=1, on_done=lambda r, reused: seen.append(reused)
    )
    assert seen[4:] == [False] and rerun[0].updates[-1] == 60
    stored = json.loads(study.run_path(tmp_path, longer[0]).read_text())
    assert stored["config"]["updates"] == 60 and math.isnan(study.RunResult.from_dict(stored).losses[0])


def test_evaluated_network_is_the_polyak_average(
    double_integrator_evaluation: tuple[study.EvaluationSet, study.EvaluationSet],
) -> None:
    cfg = study.RunConfig(system="double_integrator", updates=300, eval_every=100)
    online = study.train(dataclasses.replace(cfg, average_rate=0.0), double_integrator_evaluation)
    copied = study.train(dataclasses.replace(cfg, average_rate=1.0), double_integrator_evaluation)
    slow = study.train(dataclasses.replace(cfg, average_rate=0.001), double_integrator_evaluation)
    assert copied.uniform_accuracy == online.uniform_accuracy
    assert copied.losses == online.losses  # the average never enters training
    assert slow.losses == online.losses
    # After 300 updates at rate 0.001 the average is still mostly the initial network.
    assert abs(slow.uniform_accuracy[-1] - slow.uniform_accuracy[0]) < abs(
        online.uniform_accuracy[-1] - online.uniform_accuracy[0]
    )


def test_training_is_deterministic_for_a_seed(
    double_integrator_evaluation: tuple[study.EvaluationSet, study.EvaluationSet],
) -> None:
    cfg = study.RunConfig(system="double_integrator", seed=4, updates=200, eval_every=100, double_q=True)
    a = study.train(cfg, double_integrator_evaluation)
    b = study.train(cfg, double_integrator_evaluation)
    assert a.uniform_accuracy == b.uniform_accuracy and a.losses == b.losses


def test_cli_writes_the_study_outputs_and_resumes(tmp_path, monkeypatch, capsys) -> None:
    from hjspar.cli import experiment

    coarse = dataclasses.replace(study.SYSTEMS["double_integrator"], ground_truth_shape=(61, 61))
    monkeypatch.setitem(study.SYSTEMS, "double_integrator", coarse)
    argv = [
        "appendix-a",
        "-o",
        str(tmp_path),
        "--systems",
        "double_integrator",
        "--seeds",
        "2",
        "--updates",
        "60",
        "--workers",
        "1",
        "--taus",
        "1",
        "--methods",
        "vanilla,clipped",
    ]
    assert experiment.main(argv) == 0
    for name in (
        "table.csv",
        "table.md",
        "curves.csv",
        "command.txt",
        "fig5_double_integrator.png",
        "fig6.png",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    assert len(list((tmp_path / "runs").glob("*.json"))) == 4
    table = (tmp_path / "table.csv").read_text().splitlines()
    assert len(table) == 3 and table[0].startswith("system,tau,double_q,seeds")
    assert "hjspar-experiment appendix-a -o" in (tmp_path / "command.txt").read_text()
    capsys.readouterr()
    assert experiment.main(argv) == 0
    assert capsys.readouterr().out.count("(stored)") == 4


def test_cli_rejects_unknown_systems(tmp_path, capsys) -> None:
    from hjspar.cli import experiment

    assert experiment.main(["appendix-a", "-o", str(tmp_path), "--systems", "pendulum"]) == 2
    assert "hjspar-experiment appendix-a: error: --systems: unknown ['pendulum']" in capsys.readouterr().err
