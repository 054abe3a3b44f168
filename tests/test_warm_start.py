"""The dueling critic's warm start: the nominal model's advantage and the action-gap diagnostic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hjspar.nn import OBSERVATION_DIM, ResidualQNetwork
from hjspar.pretrain.critic import CriticPretrainConfig, _fit_residual_critic, action_gap, hj_advantage


def _states_on_track(value, count: int, rng: np.random.Generator) -> np.ndarray:
    track = value.track
    s = rng.uniform(0, track.length, count)
    xy = track.position(s)
    ahead = track.position(s + 1.0)
    heading = np.arctan2(ahead[:, 1] - xy[:, 1], ahead[:, 0] - xy[:, 0])
    normal = np.column_stack([-np.sin(heading), np.cos(heading)])
    xy = xy + normal * rng.uniform(-3, 3, (count, 1))
    return np.column_stack([xy, rng.uniform(2, 20, count), heading + rng.normal(0, 0.3, count)])


def test_the_hj_advantage_is_never_positive_and_zero_at_the_safe_control(oval_value) -> None:
    rng = np.random.default_rng(0)
    states = _states_on_track(oval_value, 400, rng)
    safe = oval_value.optimal_control(states).astype(np.float32)
    random = rng.uniform(-1, 1, (400, 2)).astype(np.float32)
    at_random, at_safe = hj_advantage(oval_value, states, random), hj_advantage(oval_value, states, safe)
    assert np.all(at_random <= 1e-6) and np.mean(at_random < -1e-3) > 0.5
    np.testing.assert_allclose(at_safe, 0.0, atol=1e-5)
    # braking harder never helps where dV/dv > 0 (the value prefers speed), and vice versa
    gradient = oval_value.gradient(states)
    brake, drive = random.copy(), random.copy()
    brake[:, 1], drive[:, 1] = -1.0, 1.0
    prefers_speed = gradient[:, 2] > 1e-3
    assert np.all(
        hj_advantage(oval_value, states[prefers_speed], drive[prefers_speed])
        >= hj_advantage(oval_value, states[prefers_speed], brake[prefers_speed]) - 1e-6
    )


def test_the_action_gap_tells_a_confounded_critic_from_a_sound_one() -> None:
    """A critic that learned 'braking means unsafe' scores the braking HJ action below a random
    one: its gap is negative; one that prefers the HJ action has a positive gap."""
    obs = torch.zeros(500, 33)
    hj_actions = torch.tensor([[0.0, -1.0]]).repeat(500, 1)  # the shield brakes

    def confounded(x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return 3.0 + u[:, 1]

    def sound(x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return 3.0 - (u - hj_actions[: len(u)]).square().sum(1)

    bad = action_gap(confounded, obs, hj_actions, np.random.default_rng(0))
    good = action_gap(sound, obs, hj_actions, np.random.default_rng(0))
    assert bad["negative"] > 0.95 and bad["mean"] < 0
    assert good["negative"] == 0.0 and good["mean"] > 0 and good["records"] == 500


def test_the_residual_warm_start_fits_r_onto_v_hj_minus_l() -> None:
    """With V_HJ(x) = l(x) + 1 + 0.5 x_1 (both functions of the observation), R learns the
    1 + 0.5 x_1 that l does not explain: l + R fits V_HJ, R alone does not, at any action."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    obs = torch.as_tensor(rng.normal(size=(1024, OBSERVATION_DIM)).astype(np.float32))
    l = 2.0 * obs[:, 0] + 3.0
    values = l + 1.0 + 0.5 * obs[:, 1]
    actions = rng.uniform(-1, 1, (1024, 2)).astype(np.float32)
    critic = ResidualQNetwork()
    config = CriticPretrainConfig(epochs=40, advantage_target="zero", lr=3e-3)
    zero = lambda u, picked: torch.zeros(len(picked))  # noqa: E731
    history = _fit_residual_critic(
        critic, obs, actions, values - l, torch.arange(1024), zero, config, rng, log=lambda s: None
    )
    assert history[-1] < 0.1 * history[0]
    with torch.no_grad():
        other = torch.as_tensor(rng.uniform(-1, 1, (1024, 2)).astype(np.float32))
        for u in (torch.as_tensor(actions), other):
            r = critic(obs, u)
            assert torch.mean((l + r - values) ** 2) < 0.05 * torch.mean((r - values) ** 2)
            assert torch.mean((l + r - values) ** 2) < 0.1


def test_the_report_prints_the_papers_unknown_share_of_positives_as_na(tmp_path: Path) -> None:
    from hjspar.pretrain.critic import PAPER_TABLE3, write_report

    row = {"f1": 0.5, "precision": 0.5, "recall": 0.5, "positives": 0.25}
    gap = {"records": 3, "mean": 0.1, "p05": 0.0, "negative": 0.0}
    report = {
        "records": {"train": 9, "held_out": 3},
        "held_out_mae": 0.1,
        "advantage_target": "hj",
        "table3_hj": {"3": row},
        "action_gap": {
            "margin": 3.0,
            "initialisation": gap,
            "warm_start": gap,
            "executed_action_regression": gap,
        },
        "paper_table3": {
            f"{t:g}": dict(zip(("f1", "precision", "recall"), v, strict=True))
            for t, v in PAPER_TABLE3.items()
        },
    }
    write_report(report, tmp_path / "critic.pt")
    lines = (tmp_path / "critic.md").read_text().splitlines()
    paper = lines.index("| paper (Table 3) | F1 | precision | recall | positives |")
    assert lines[paper + 2] == "| V_S <= 3 | 0.65 | 0.74 | 0.59 | n/a |"
    assert "| V_S <= 3 | 0.50 | 0.50 | 0.50 | 25.0% |" in lines
