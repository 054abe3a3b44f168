"""``hjspar-experiment safety-policy RUNDIR ...``: what a SPAR run's safety policy does, read off
its checkpoint (``hjspar.training.diagnostics.safety_policy_spread``).

For each run: on the last ``--last`` transitions of its replay buffer, split into the states where
the safety policy acted and the others, pi_S's spread, its mean action, how much the objective it
maximises varies over the action square, and Q_S at its action. One markdown table on stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from hjspar.agents.spar import SPAR
from hjspar.training.checkpoint import read_checkpoint
from hjspar.training.config import read_run_config
from hjspar.training.diagnostics import UNIFORM_ACTION_STD, safety_policy_spread
from hjspar.training.replay import ReplayBuffer

COLUMNS = (
    "run",
    "step",
    "states",
    "driver",
    "pi_S share",
    "speed (m/s)",
    "l (m)",
    "std steer",
    "std accel",
    "mean steer",
    "mean accel",
    "objective range (m)",
    "mean action gap (m)",
    "Q_S (m)",
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", type=Path, nargs="+", metavar="RUNDIR", help="SPAR run directories")
    p.add_argument("--last", type=int, default=25_000, help="the replay's most recent rows (default 25000)")
    p.add_argument("--states", type=int, default=500, help="states sampled per driver (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the state sample and pi_S's draws")


def load_spar_run(rundir: Path) -> tuple[SPAR, ReplayBuffer, int]:
    """(the learner, its replay buffer, the checkpoint's step) of a SPAR run; ValueError otherwise.
    The HJ variants' switches are off: the probe reads pi_S and Q_S, not the static value."""
    config = read_run_config(rundir / "config.json")
    if config.agent != "spar":
        raise ValueError(f"{rundir / 'config.json'}: a {config.agent} run; expected a SPAR run")
    tensors, state = read_checkpoint(rundir / "checkpoint")
    spar = dataclasses.replace(config.spar, hj_fallback=False, hj_shield=False, hj_handover_steps=0)
    learner = SPAR(spar, None, "cpu")
    try:
        learner.load_state_dict(tensors["learner"])
    except (KeyError, RuntimeError) as err:
        raise ValueError(
            f"{rundir / 'checkpoint'}: the learner file does not fit its config ({err})"
        ) from err
    return learner, ReplayBuffer.load(rundir / "checkpoint" / state["replay_file"]), int(state["step"])


def recent_rows(buffer: ReplayBuffer, count: int) -> np.ndarray:
    """The indices of the ``count`` most recently written rows, oldest first."""
    count = min(count, len(buffer))
    return (buffer.position - count + np.arange(count)) % buffer.capacity


def probe_rows(rundir: Path, last: int, states: int, seed: int) -> list[dict[str, object]]:
    learner, buffer, step = load_spar_run(rundir)
    rows = recent_rows(buffer, last)
    rescued = buffer.intervened[rows] > 0.5
    rng = np.random.default_rng(seed)
    table = []
    for driver, chosen in (("pi_S", rows[rescued]), ("learner", rows[~rescued])):
        if chosen.size == 0:
            continue
        chosen = rng.choice(chosen, min(states, chosen.size), replace=False)
        stats = safety_policy_spread(learner, buffer.obs[chosen], buffer.l[chosen], seed=seed)
        table.append(
            {
                "run": str(rundir),
                "step": step,
                "states": int(stats["states"]),
                "driver": driver,
                "pi_S share": f"{rescued.mean():.2f}",
                "speed (m/s)": f"{np.median(buffer.obs[chosen, -1]):.1f}",
                "l (m)": f"{np.median(buffer.l[chosen]):.2f}",
                **{
                    key.replace("_", " ") + unit: f"{stats[key]:+.3f}"
                    if "mean" in key
                    else f"{stats[key]:.3f}"
                    for key, unit in (
                        ("std_steer", ""),
                        ("std_accel", ""),
                        ("mean_steer", ""),
                        ("mean_accel", ""),
                        ("objective_range", " (m)"),
                        ("mean_action_gap", " (m)"),
                    )
                },
                "Q_S (m)": f"{stats['safety_q']:.2f}",
            }
        )
    return table


def run(args: argparse.Namespace) -> int:
    if args.last < 1 or args.states < 1:
        raise ValueError("--last and --states: expected positive counts")
    rows = [row for rundir in args.runs for row in probe_rows(rundir, args.last, args.states, args.seed)]
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for row in rows:
        print("| " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
    print(
        f"\nstd: of 32 draws of pi_S per state ({UNIFORM_ACTION_STD:.3f} for a uniform policy); mean: "
        "pi_S's mean action, the one an intervention applies; objective: A_S (R for the residual "
        "critic) over a 9 x 9 grid of the action square; gap: at the mean action minus the grid's best"
    )
    return 0
