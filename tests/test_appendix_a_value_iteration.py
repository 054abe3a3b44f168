"""The discounted fixed point of Eq. 6 (appendix_a_value_iteration): a fixed point, never above
l, and closer to the true safe set as gamma grows."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hjspar.experiments import appendix_a as study
from hjspar.experiments import appendix_a_value_iteration as vi

SHAPE = (61, 81)


def _analytic_safe(states: np.ndarray) -> np.ndarray:
    """The double integrator's safe set: |x| <= 1 and the braking stop x + v|v|/2 stays inside."""
    x, v = states[:, 0], states[:, 1]
    return (np.abs(x) <= 1.0) & (np.abs(x + v * np.abs(v) / 2.0) <= 1.0)


@pytest.fixture(scope="module")
def fixed_points() -> dict[float, tuple]:
    system = study.SYSTEMS["double_integrator"]
    return {gamma: vi.value_iteration(system, SHAPE, gamma, tol=1e-6) for gamma in (0.9, 0.99)}


def test_the_result_is_the_fixed_point_of_eq6_and_never_above_l(fixed_points: dict[float, tuple]) -> None:
    system = study.SYSTEMS["double_integrator"]
    for gamma, (grid, value) in fixed_points.items():
        states = grid.states().reshape(-1, 2)
        margin = system.margin(states).reshape(SHAPE)
        best = np.max(
            [
                vi.interpolate(grid, value, system.step(states, np.full(len(states), u), 0.05))
                for u in (-1, 1)
            ],
            axis=0,
        ).reshape(SHAPE)
        backup = (1 - gamma) * margin + gamma * np.minimum(margin, best)
        assert np.abs(backup - value).max() < 1e-5
        assert np.all(value <= margin + 1e-12)


def test_a_higher_discount_classifies_closer_to_the_true_safe_set(fixed_points: dict[float, tuple]) -> None:
    states = study.SYSTEMS["double_integrator"].sample_states(np.random.default_rng(0), 20_000)
    truth = _analytic_safe(states)
    errors = {
        g: np.mean((vi.interpolate(grid, v, states) >= 0) != truth) for g, (grid, v) in fixed_points.items()
    }
    assert errors[0.99] < errors[0.9] and errors[0.99] < 0.03


def test_a_gamma_outside_the_unit_interval_is_refused() -> None:
    with pytest.raises(ValueError, match="gamma must lie in"):
        vi.value_iteration(study.SYSTEMS["double_integrator"], SHAPE, 1.0)


def test_the_command_prints_both_accuracies(tmp_path: Path, monkeypatch, capsys) -> None:
    coarse = dataclasses.replace(study.SYSTEMS["double_integrator"], ground_truth_shape=(61, 61))
    monkeypatch.setitem(study.SYSTEMS, "double_integrator", coarse)
    argv = ["double_integrator", "0.95", "--shape", "31,41", "--ground-truth", str(tmp_path)]
    assert vi.main(argv) == 0
    line = capsys.readouterr().out
    assert line.startswith("double_integrator (31, 41) gamma 0.95: uniform ") and "band" in line
