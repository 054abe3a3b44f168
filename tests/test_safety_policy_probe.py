"""``safety_policy_spread`` and ``hjspar-experiment safety-policy``: the spread of pi_S and what it
maximises, read off a SPAR learner and a run's checkpoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import tiny_oval_config
from hjspar.agents import SPAR, SPARConfig
from hjspar.cli import experiment as experiment_cli
from hjspar.nn import OBSERVATION_DIM
from hjspar.training import Trainer
from hjspar.training.diagnostics import UNIFORM_ACTION_STD, safety_policy_spread


def _states(count: int = 200) -> np.ndarray:
    return np.random.default_rng(0).normal(size=(count, OBSERVATION_DIM)).astype(np.float32)


def test_a_known_objective_gives_its_range_and_the_mean_actions_gap() -> None:
    """pi_S maximising A_S(x, u) = steer: over the action square it spans 2, and its mean action
    misses the best steer (+1) by 1 - mean steer."""
    torch.manual_seed(0)
    spar = SPAR(SPARConfig())
    spar.safety_objective = lambda obs, action, critic=None: action[:, 0]  # type: ignore[method-assign]
    stats = safety_policy_spread(spar, _states())
    assert stats["objective_range"] == pytest.approx(2.0)
    assert stats["mean_action_gap"] == pytest.approx(stats["mean_steer"] - 1.0, abs=0.05)
    assert stats["states"] == 200


def test_the_spread_of_a_wide_a_narrow_and_a_deterministic_safety_actor() -> None:
    torch.manual_seed(0)
    spar = SPAR(SPARConfig())
    with torch.no_grad():
        spar.safety_actor.log_std_layer.weight.zero_()
        spar.safety_actor.log_std_layer.bias.fill_(-6.0)  # std 0.0025 before the squash
    narrow = safety_policy_spread(spar, _states())
    assert narrow["std_steer"] < 0.01 and narrow["std_accel"] < 0.01
    with torch.no_grad():
        spar.safety_actor.log_std_layer.bias.fill_(2.0)  # std 7.4: the squash piles it on +-1
    wide = safety_policy_spread(spar, _states())
    assert wide["std_steer"] > UNIFORM_ACTION_STD and wide["std_accel"] > UNIFORM_ACTION_STD
    deterministic = safety_policy_spread(SPAR(SPARConfig(safety_actor="deterministic")), _states())
    assert deterministic["std_steer"] == 0.0 and deterministic["std_accel"] == 0.0
    with pytest.raises(ValueError, match="obs"):
        safety_policy_spread(spar, np.zeros((0, OBSERVATION_DIM), np.float32))


def _short_run(rundir: Path, agent: str) -> None:
    config = tiny_oval_config(agent, 300, batch_size=32, buffer_size=600)
    trainer = Trainer(config, rundir, progress=False)
    trainer.run()
    trainer.close()


def test_the_command_reads_a_spar_runs_checkpoint_and_refuses_others(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _short_run(tmp_path / "spar", "spar_cold")
    assert experiment_cli.main(["safety-policy", str(tmp_path / "spar"), "--last", "300"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line for line in lines if line.startswith(f"| {tmp_path / 'spar'} |")]
    assert rows and all("| 300 |" in row for row in rows)  # the checkpoint's step
    assert {row.split(" | ")[3] for row in rows} <= {"pi_S", "learner"}

    from hjspar.nn.features import save_vae
    from hjspar.nn.vae import VAE

    save_vae(VAE(), tmp_path / "vae.pt")
    laps = ["--laps", "--vae", str(tmp_path / "vae.pt"), "--refit-alpha", "0.01", "--refit-updates", "3"]
    argv = ["safety-policy", str(tmp_path / "spar"), *laps, "--eval-max-steps", "30"]
    assert experiment_cli.main(argv) == 0
    out = capsys.readouterr().out
    lap_rows = [line for line in out.splitlines() if " | start line | " in line or " | s = " in line]
    assert len(lap_rows) == 12  # three safety actions from four start points
    for action in ("pi_S mean", "argmax A_S on a 9x9 grid", "pi_S refit, alpha 0.01"):
        assert sum(f" | {action} | " in row for row in lap_rows) == 4
    assert experiment_cli.main(["safety-policy", str(tmp_path / "spar"), "--laps"]) == 2
    assert "names no VAE file; give --vae" in capsys.readouterr().err
    assert experiment_cli.main(["safety-policy", str(tmp_path / "spar"), "--refit-alpha", "-1"]) == 2
    assert "--refit-alpha" in capsys.readouterr().err

    _short_run(tmp_path / "sac", "sac")
    assert experiment_cli.main(["safety-policy", str(tmp_path / "sac")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "config.json: a sac run; expected a SPAR run" in err
    assert experiment_cli.main(["safety-policy", str(tmp_path / "nothing")]) == 2
    assert "config.json" in capsys.readouterr().err
