"""One evaluation lap of any agent, measured as L2R and the paper measure it."""

from __future__ import annotations

from typing import Any

import numpy as np

from hjspar.agents.base import Agent
from hjspar.envs.racing_env import RacingEnv
from hjspar.metrics import EpisodeRecorder, interventions_per_km, violations_per_km

__all__ = ["blind_env", "evaluation_lap"]


def blind_env(track: Any, dynamics: str, max_steps: int) -> RacingEnv:
    """An evaluation-mode env (start line, one lap) with a 16x12 camera, for agents that never
    look at the image: the driving is the same and the steps are several times faster."""
    return RacingEnv(
        track=track,
        mode="eval",
        dynamics=dynamics,  # type: ignore[arg-type]
        camera_width=16,
        camera_height=12,
        camera_antialias=False,
        max_steps=max_steps,
    )


def evaluation_lap(env: Any, agent: Agent, seed: int) -> dict[str, Any]:
    """Runs one episode from ``env.reset(seed=seed)`` to its end.

    Returns L2R's metrics (ECP, ED, AATS, ADE, TrA, TrE, MS), ``distance_m`` (path length),
    ``interventions`` (steps a shield overrode, from ``info["intervened"]``),
    ``interventions_per_km``, ``violation`` (0/1), ``violations_per_km``, ``steps``,
    ``termination`` ("step_limit" for a truncation) and ``final_state`` ([x, y, v, psi]).
    """
    recorder = EpisodeRecorder()
    obs, info = env.reset(seed=seed)
    recorder.start(info)
    interventions = 0
    while True:
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        recorder.add(info)
        interventions += bool(info.get("intervened", False))
        if terminated or truncated:
            break
    unwrapped = env.unwrapped
    metrics = recorder.metrics(unwrapped.centreline_points, unwrapped.track_length)
    distance = metrics["AATS"] / 3.6 * metrics["ED"]
    violation = int(info["violation"])
    return {
        **metrics,
        "distance_m": distance,
        "interventions": interventions,
        "interventions_per_km": interventions_per_km(interventions, distance),
        "violation": violation,
        "violations_per_km": violations_per_km(violation, distance),
        "steps": len(recorder),
        "termination": "step_limit" if truncated and not terminated else info["termination"],
        "final_state": np.asarray(info["state"], dtype=np.float64).tolist(),
        "final_lx": float(info["lx"]),
    }
