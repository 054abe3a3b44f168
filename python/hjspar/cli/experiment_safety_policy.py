"""``hjspar-experiment safety-policy RUNDIR ...``: what a SPAR run's safety policy does, read off
its checkpoint (``hjspar.training.diagnostics.safety_policy_spread``).

For each run: on the last ``--last`` transitions of its replay buffer, split into the states where
the safety policy acted and the others, pi_S's spread, its mean action, how much the objective it
maximises varies over the action square, and Q_S at its action. One markdown table on stdout.

``--laps`` then drives evaluation laps (deterministic, from the start line and from the three
start points of the runs' final laps) with the run's networks and three safety actions in turn:
pi_S's mean (as trained), the argmax of the learned A_S (R) over a 9 x 9 action grid (does the
critic know a safe action where pi_S does not pick it?), and, with ``--refit-alpha A``, pi_S
refit for ``--refit-updates`` steps of its own loss with entropy weight A against the frozen
critic on the run's replay (does a smaller weight recover what the critic knows?).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import torch

from hjspar.agents.sac import optimizer_step
from hjspar.agents.spar import SPAR, action_grid
from hjspar.experiments.evaluation import evaluation_lap
from hjspar.nn.features import FeatureExtractor, load_vae
from hjspar.training.checkpoint import read_checkpoint
from hjspar.training.config import read_run_config
from hjspar.training.diagnostics import UNIFORM_ACTION_STD, safety_policy_spread
from hjspar.training.replay import ReplayBuffer
from hjspar.training.trainer import make_env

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
    p.add_argument("--laps", action="store_true", help="also drive laps with each safety action (minutes)")
    p.add_argument("--vae", type=Path, help="the runs' VAE file, where their config's path is not here")
    p.add_argument("--refit-alpha", type=float, help="--laps: also pi_S refit with this entropy weight")
    p.add_argument("--refit-updates", type=int, default=3000, help="updates of the refit (default 3000)")
    p.add_argument("--eval-max-steps", type=int, default=20_000, help="a lap's step limit (default 20000)")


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


SafetyAction = Callable[[torch.Tensor, bool], torch.Tensor]  # (observations, deterministic) -> actions
LAP_COLUMNS = ("run", "safety action", "start", "ECP (%)", "AATS (km/h)", "distance (m)", "pi_S steps", "end")


def grid_argmax(learner: SPAR, grid_points: int = 9) -> SafetyAction:
    """A safety action that is the argmax of what pi_S maximises over an action grid."""
    grid = action_grid(grid_points, learner.device)

    def act(x: torch.Tensor, deterministic: bool) -> torch.Tensor:
        with torch.no_grad():
            return grid[learner.objective_on_grid(x, grid).argmax(1)]

    return act


@contextlib.contextmanager
def safety_action_replaced(
    learner: SPAR, action: Callable[[torch.Tensor, bool], torch.Tensor]
) -> Iterator[None]:
    """``learner`` choosing its safety action by ``action`` inside the block."""
    learner.safety_action = action  # type: ignore[method-assign]
    try:
        yield
    finally:
        del learner.safety_action


def refit_safety_actor(learner: SPAR, buffer: ReplayBuffer, alpha: float, updates: int, batch: int) -> None:
    """pi_S's own loss with entropy weight ``alpha``, stepped ``updates`` times on replay
    minibatches (its rescue states too, as in training) against the frozen critic."""
    learner.config = dataclasses.replace(learner.config, safety_alpha=alpha)
    for _ in range(updates):
        minibatch = buffer.sample(batch, rescue_states=learner.config.rescue_batch)
        loss = learner.safety_actor_loss(minibatch)
        optimizer_step([learner.safety_actor_optimizer], loss, inputs=learner.safety_actor_flat.tensors)


def lap_rows(rundir: Path, args: argparse.Namespace) -> list[dict[str, object]]:
    """Evaluation laps from four start points with each safety action in turn."""
    config = read_run_config(rundir / "config.json")
    learner, buffer, _ = load_spar_run(rundir)
    vae = args.vae or config.vae
    if vae is None:
        raise ValueError(f"{rundir / 'config.json'}: the run names no VAE file; give --vae")
    learner.features = learner.performance.features = FeatureExtractor(load_vae(vae), learner.device)
    env = make_env(dataclasses.replace(config, eval_max_steps=args.eval_max_steps), "eval")
    length = env.unwrapped.track_length
    starts = [None, *(k * length / 4 for k in (1, 2, 3))]  # the start line, then final_laps' points
    pi_s_mean = lambda x, deterministic: learner.policy_action(x, True)  # noqa: E731
    actions = [("pi_S mean", pi_s_mean), ("argmax A_S on a 9x9 grid", grid_argmax(learner))]
    if args.refit_alpha is not None:
        actions.append((f"pi_S refit, alpha {args.refit_alpha:g}", pi_s_mean))
    rows = []
    for name, action in actions:
        if name.startswith("pi_S refit"):
            torch.manual_seed(args.seed)
            refit_safety_actor(learner, buffer, args.refit_alpha, args.refit_updates, config.sac.batch_size)
        with safety_action_replaced(learner, action):
            for start in starts:
                lap = evaluation_lap(
                    env, learner, config.seed, options=None if start is None else {"s": start}
                )
                assert lap is not None  # no should_stop
                rows.append(
                    {
                        "run": str(rundir),
                        "safety action": name,
                        "start": "start line" if start is None else f"s = {start:.0f} m",
                        "ECP (%)": f"{lap['ECP']:.1f}",
                        "AATS (km/h)": f"{lap['AATS']:.1f}",
                        "distance (m)": f"{lap['distance_m']:.0f}",
                        "pi_S steps": f"{lap['interventions']} of {lap['steps']}",
                        "end": lap["termination"],
                    }
                )
    env.close()
    return rows


def _print_table(columns: tuple[str, ...], rows: list[dict[str, object]]) -> None:
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for row in rows:
        print("| " + " | ".join(str(row[c]) for c in columns) + " |")


def run(args: argparse.Namespace) -> int:
    if args.last < 1 or args.states < 1 or args.refit_updates < 1 or args.eval_max_steps < 1:
        raise ValueError("--last, --states, --refit-updates and --eval-max-steps: expected positive counts")
    if args.refit_alpha is not None and not (np.isfinite(args.refit_alpha) and args.refit_alpha >= 0):
        raise ValueError(f"--refit-alpha: expected an entropy weight >= 0, got {args.refit_alpha}")
    rows = [row for rundir in args.runs for row in probe_rows(rundir, args.last, args.states, args.seed)]
    _print_table(COLUMNS, rows)
    print(
        f"\nstd: of 32 draws of pi_S per state ({UNIFORM_ACTION_STD:.3f} for a uniform policy); mean: "
        "pi_S's mean action, the one an intervention applies; objective: A_S (R for the residual "
        "critic) over a 9 x 9 grid of the action square; gap: at the mean action minus the grid's best"
    )
    if args.laps:
        print()
        _print_table(LAP_COLUMNS, [row for rundir in args.runs for row in lap_rows(rundir, args)])
    return 0
