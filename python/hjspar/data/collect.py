"""SafeRandom rollouts recorded as a transition dataset: the paper's pretraining set.

Episodes run in training mode (L2R's random spawns) with the default 192x144 camera, whose
frames are stored as SPAR's 42x144 crop. Episode ``e`` of a collection with seed ``seed`` is
seeded from ``(seed, e)`` alone, so a resumed collection continues with the same episodes an
uninterrupted one would have run (the episode cut by the interruption starts afresh under a new
id).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hjspar.agents.random import RandomAgent
from hjspar.data.crop import spar_crop
from hjspar.data.dataset import RECORD_FIELDS, DatasetWriter
from hjspar.envs.racing_env import RacingEnv
from hjspar.track_value import TrackValue
from hjspar.wrappers.shield import SafetyShield, ValueLike, resolve_value

__all__ = ["CollectionReport", "collect"]


@dataclasses.dataclass(frozen=True)
class CollectionReport:
    records: int  # in the dataset after this call
    new_records: int
    episodes: int  # finished by this call
    seconds: float

    @property
    def records_per_second(self) -> float:
        return self.new_records / self.seconds if self.seconds > 0 else float("nan")


def _observation_record(obs: dict[str, np.ndarray], info: dict[str, Any], episode: int) -> dict[str, Any]:
    return {
        "image": spar_crop(obs["image"]),
        "speed": float(obs["speed"][0]),
        "state": info["state"],
        "lx": info["lx"],
        "hj_value": info["hj_value"],
        "safe_action": info["safe_action"],
        "episode": episode,
        "step": info["steps"],
    }


def _empty_step() -> dict[str, Any]:
    zero2 = np.zeros(2, dtype=np.float32)
    return {
        "action": zero2,
        "agent_action": zero2,
        "intervened": False,
        "reward": 0.0,
        "cost": 0.0,
        "final": False,
        "terminated": False,
        "violation": False,
    }


def collect(
    out: str | os.PathLike[str],
    *,
    track: Any,
    value: ValueLike,
    margin: float,
    steps: int,
    seed: int = 0,
    dynamics: str = "dynamic",
    creep_speed: float = 2.0,
    max_episode_steps: int = 50_000,
    shard_size: int = 10_000,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> CollectionReport:
    """Runs SafeRandom until the dataset at ``out`` holds ``steps`` records.

    Every environment step adds the record of the state it was taken from; every episode end
    adds the final observation. ``progress`` is called with (records so far, target) every
    ``PROGRESS_EVERY`` records and at the end (an episode can hold thousands of records).
    """
    if steps < 1:
        raise ValueError(f"steps: expected >= 1, got {steps}")
    value = resolve_value(value)
    metadata = _metadata(track, value, margin, seed, dynamics, max_episode_steps) | {
        "creep_speed": creep_speed
    }
    race = RacingEnv(track=track, mode="train", dynamics=dynamics, max_steps=max_episode_steps)  # type: ignore[arg-type]
    env = SafetyShield(race, value, margin, creep_speed=creep_speed)
    start_time = time.perf_counter()
    finished = 0
    with DatasetWriter(out, metadata, shard_size=shard_size, resume=resume) as writer:
        initial = writer.records
        episode = writer.next_episode
        report = _progress_every(PROGRESS_EVERY, progress, steps)
        while writer.records < steps:
            _run_episode(env, writer, episode, seed, steps, report)
            finished += 1
            episode += 1
        if progress is not None:
            progress(writer.records, steps)
        records = writer.records
    env.close()
    return CollectionReport(records, records - initial, finished, time.perf_counter() - start_time)


PROGRESS_EVERY = 100  # records between progress calls


def _progress_every(
    every: int, progress: Callable[[int, int], None] | None, target: int
) -> Callable[[int], None]:
    """A per-record hook calling ``progress(records, target)`` every ``every`` records."""

    def report(records: int) -> None:
        if progress is not None and records % every == 0:
            progress(records, target)

    return report


def _run_episode(
    env: SafetyShield,
    writer: DatasetWriter,
    episode: int,
    seed: int,
    budget: int,
    report: Callable[[int], None] = lambda records: None,
) -> None:
    """One SafeRandom episode (stopped early, unfinished, when the record budget is reached)."""
    seeds = np.random.SeedSequence([seed, episode]).generate_state(2)
    agent = RandomAgent(int(seeds[1]))
    obs, info = env.reset(seed=int(seeds[0]))
    while True:
        record = _observation_record(obs, info, episode)
        if writer.records + 1 >= budget:  # the budget's last record ends the episode unfinished
            writer.append(record | _empty_step() | {"final": True})
            return
        action = agent.act(obs, info)
        obs, reward, terminated, truncated, next_info = env.step(action)
        writer.append(
            record
            | {
                "action": next_info["applied_action"],
                "agent_action": next_info["agent_action"],
                "intervened": next_info["intervened"],
                "reward": reward,
                "cost": next_info["cost"],
                "final": False,
                "terminated": False,
                "violation": False,
            }
        )
        report(writer.records)
        info = next_info
        if terminated or truncated:
            writer.append(
                _observation_record(obs, info, episode)
                | _empty_step()
                | {"final": True, "terminated": terminated, "violation": info["violation"]}
            )
            return


def _metadata(
    track: Any, value: TrackValue, margin: float, seed: int, dynamics: str, max_episode_steps: int
) -> dict[str, Any]:
    return {
        "collector": "SafeRandom",
        "track": str(track) if isinstance(track, (str, Path)) else value.track.source,
        "track_fingerprint": value.track.fingerprint,
        "value_preset": value.params.preset,
        "margin": float(margin),
        "seed": int(seed),
        "dynamics": dynamics,
        "max_episode_steps": int(max_episode_steps),
        "camera": [192, 144],
        "crop": "SPAR: resize to 144x144, rows 68..110",
        "fields": sorted(RECORD_FIELDS),
    }
