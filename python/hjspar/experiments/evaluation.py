"""One evaluation lap of any agent, measured as L2R and the paper measure it."""

from __future__ import annotations

from collections.abc import Callable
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


def evaluation_lap(
    env: Any,
    agent: Agent,
    seed: int,
    deterministic: bool = True,
    should_stop: Callable[[], bool] | None = None,
    options: dict[str, Any] | None = None,
) -> dict[str, Any] | None:
    """Runs one episode from ``env.reset(seed=seed, options=options)`` to its end, the agent
    acting ``deterministic``-ally (L2R's and the paper's evaluation; ``options={"s": s}`` starts
    it at arc length s instead of the start line).

    Returns L2R's metrics (ECP, ED, AATS, ADE, TrA, TrE, MS), ``return`` (the env's rewards
    summed), ``distance_m`` (path length), ``interventions`` (intervened steps: a shield's, from
    ``info["intervened"]``, or the agent's own safety layer's, from its ``intervened`` attribute
    after each ``act``, as SPAR sets it), ``intervention_events`` (maximal runs of intervened
    steps), both per km, ``violation`` (0/1), ``violations_per_km``, ``steps``, ``termination``
    ("step_limit" for a truncation), ``final_state`` ([x, y, v, psi]) and ``final_lx``. None when
    ``should_stop`` (asked after every step) says so before the episode ends.
    """
    recorder = EpisodeRecorder()
    obs, info = env.reset(seed=seed, options=options)
    recorder.start(info)
    interventions = events = 0
    total_reward = 0.0
    previous = False
    while True:
        action = agent.act(obs, info, deterministic=deterministic)
        own = bool(getattr(agent, "intervened", False))
        obs, reward, terminated, truncated, info = env.step(action)
        recorder.add(info)
        total_reward += float(reward)
        intervened = own or bool(info.get("intervened", False))
        interventions += intervened
        events += intervened and not previous
        previous = intervened
        if terminated or truncated:
            break
        if should_stop is not None and should_stop():
            return None
    unwrapped = env.unwrapped
    metrics = recorder.metrics(unwrapped.centreline_points, unwrapped.track_length)
    distance = metrics["AATS"] / 3.6 * metrics["ED"]
    violation = int(info["violation"])
    return {
        **metrics,
        "return": total_reward,
        "distance_m": distance,
        "interventions": interventions,
        "interventions_per_km": interventions_per_km(interventions, distance),
        "intervention_events": events,
        "intervention_events_per_km": interventions_per_km(events, distance),
        "violation": violation,
        "violations_per_km": violations_per_km(violation, distance),
        "steps": len(recorder),
        "termination": "step_limit" if truncated and not terminated else info["termination"],
        "final_state": np.asarray(info["state"], dtype=np.float64).tolist(),
        "final_lx": float(info["lx"]),
    }
