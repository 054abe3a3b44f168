"""Where the learned safety value departs from the HJ one: V_S - V_HJ binned by a state quantity.

SPAR's claim is that the online update corrects a nominal value that is wrong in places. The
trainer records, at every step of a SPAR run with an HJ value file, the learned V_S(x) (the
intervention test's value), the HJ value at the true state, the speed and the signed distance to
the edge l(x); every log interval it writes the mean of V_S - V_HJ per speed bin and per l bin
(negative: the learned value is more conservative than the nominal model's there) to
``critic_gap.csv`` and TensorBoard (``critic_gap/``).

What the safety policy's choice is worth: :func:`safety_policy_spread` measures, on given states,
how widely pi_S spreads its samples and how much the part of Q_S it maximises (A_S, or R for the
residual critic) varies over the whole action square. A squashed-Gaussian pi_S with the fixed
entropy weight alpha_S tends to a Boltzmann policy exp(A_S / alpha_S): where A_S spans less than
alpha_S over all actions, pi_S is nearly uniform and its mean, the action an intervention applies,
sits near the centre of the square whatever the state. ``hjspar-experiment safety-policy`` reads
it off a run's checkpoint.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from hjspar.agents.spar import action_grid

if TYPE_CHECKING:
    from hjspar.agents.spar import SPAR

__all__ = [
    "GAP_COLUMNS",
    "L_EDGES",
    "SPEED_EDGES",
    "UNIFORM_ACTION_STD",
    "bin_label",
    "binned_gap",
    "read_gap_rows",
    "safety_policy_spread",
]

SPEED_EDGES = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, np.inf)  # m/s
L_EDGES = (-np.inf, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, np.inf)  # m from the edge
GAP_COLUMNS = ("step", "by", "bin", "count", "gap_mean", "gap_std")
UNIFORM_ACTION_STD = 1.0 / np.sqrt(3.0)  # the std of a uniform draw on [-1, 1]


def bin_label(low: float, high: float) -> str:
    """'5-10', '30+', '<0' for the bin [low, high)."""
    if np.isinf(high):
        return f"{low:g}+"
    if np.isinf(low):
        return f"<{high:g}"
    return f"{low:g}-{high:g}"


def binned_gap(
    gap: np.ndarray, quantity: np.ndarray, edges: Sequence[float], step: int, by: str
) -> list[dict[str, Any]]:
    """One row per non-empty bin [edges[i], edges[i+1]) of ``quantity``: the count, mean and std
    of ``gap`` there."""
    gap, quantity = np.asarray(gap, np.float64), np.asarray(quantity, np.float64)
    if gap.shape != quantity.shape:
        raise ValueError(f"gap and quantity: expected the same shape, got {gap.shape} and {quantity.shape}")
    rows = []
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        inside = (quantity >= low) & (quantity < high) & np.isfinite(gap)
        if inside.any():
            values = gap[inside]
            rows.append(
                {
                    "step": step,
                    "by": by,
                    "bin": bin_label(low, high),
                    "count": int(inside.sum()),
                    "gap_mean": float(values.mean()),
                    "gap_std": float(values.std()),
                }
            )
    return rows


def read_gap_rows(path: Path, up_to: int) -> list[dict[str, Any]]:
    """The rows of a ``critic_gap.csv`` logged at or before step ``up_to`` (a resumed run drops
    what it logged after its checkpoint and logs it again)."""
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [row for row in csv.DictReader(f) if int(row["step"]) <= up_to]


def safety_policy_spread(
    learner: SPAR,
    obs: np.ndarray,
    l: np.ndarray | None = None,
    samples: int = 32,
    grid_points: int = 9,
    seed: int = 0,
) -> dict[str, float]:
    """On the observation vectors ``obs`` (N, D), with l(x) of each (``l``, which only the residual
    critic reads), averaged or the median over the states:

    - ``std_steer``, ``std_accel``: the std of ``samples`` draws of pi_S per state (0 for a
      deterministic pi_S; ``UNIFORM_ACTION_STD`` = 0.577 for a uniform one);
    - ``mean_steer``, ``mean_accel``: pi_S's mean action;
    - ``objective_range``: the median over states of max - min of what pi_S maximises (A_S, R)
      over a ``grid_points`` x ``grid_points`` grid of the action square, in metres;
    - ``mean_action_gap``: the median of that objective at pi_S's mean action minus its grid max;
    - ``safety_q``: the median of Q_S(x, pi_S(x)) at the mean action (the release's test value;
      the dueling critic's V_S alone is not identified apart from A_S).
    """
    if obs.ndim != 2 or len(obs) == 0:
        raise ValueError(f"obs: expected a non-empty (N, D) array, got shape {obs.shape}")
    x = torch.as_tensor(obs, dtype=torch.float32, device=learner.device)
    with torch.no_grad(), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        mean = learner.policy_action(x, deterministic=True)
        draws = torch.stack([learner.policy_action(x, deterministic=False) for _ in range(samples)])
        objective = learner.objective_on_grid(x, action_grid(grid_points, learner.device))
        at_mean = learner.safety_objective(x, mean)
        lx = None if l is None else torch.as_tensor(l, dtype=torch.float32, device=learner.device)
        q = learner.safety_q(learner.safety_critic, x, mean, lx)
    spread = draws.std(0).mean(0)
    best = objective.max(1).values
    return {
        "states": float(len(x)),
        "std_steer": float(spread[0]),
        "std_accel": float(spread[1]),
        "mean_steer": float(mean[:, 0].mean()),
        "mean_accel": float(mean[:, 1].mean()),
        "objective_range": float((best - objective.min(1).values).median()),
        "mean_action_gap": float((at_mean - best).median()),
        "safety_q": float(q.median()),
    }
