"""Open-loop drift of the nominal kinematic model from the dynamic car under the same controls.

This is the model error an HJ value computed on the kinematic car ignores, and that SPAR's
learned safety critic is meant to close (the paper needed a 4.2 m margin for SafeSAC's value).

A pure-pursuit lap of the track with the dynamic car gives realistic controls and the true
trajectory. From every ``--stride``-th step, a kinematic car starts at the dynamic car's pose
and speed and replays the same controls open loop; the position gap after each horizon is
reported (median, 95th percentile, max), with the speeds at which the windows started.

Usage: python bench/model_gap.py [--track thruxton] [--horizons 0.6 1 2 3] [--stride 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import gymnasium
import numpy as np

import hjspar  # noqa: F401  (registers the env ids)
from hjspar import vehicle
from hjspar._atomic import atomic_write
from hjspar._native import core
from hjspar.agents import PurePursuitDriver


def driven_lap(track: str, max_steps: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Controls (N, 2) and true states (N + 1, 4) [x, y, v, psi] of a dynamic-car lap."""
    env = gymnasium.make("hjspar/Racing-v0", track=track, mode="eval", camera_width=16, camera_height=12)
    driver = PurePursuitDriver(env.unwrapped.track)
    _, info = env.reset(seed=0)
    actions, states = [], [info["state"]]
    for _ in range(max_steps):
        action = driver.act(None, info)
        _, _, terminated, truncated, info = env.step(action)
        actions.append(action)
        states.append(info["state"])
        if terminated or truncated:
            break
    return np.asarray(actions, np.float64), np.asarray(states), info["termination"]


def drift(
    actions: np.ndarray, states: np.ndarray, horizon_steps: int, stride: int
) -> tuple[np.ndarray, np.ndarray]:
    """Position gaps after `horizon_steps` for windows starting every `stride` steps."""
    car = core.sim.Car("kinematic")
    gaps, speeds = [], []
    for start in range(0, len(actions) - horizon_steps, stride):
        x, y, v, psi = states[start]
        car.reset(x, y, psi, v)
        end = car.rollout(actions[start : start + horizon_steps])[-1]
        gaps.append(np.hypot(*(end[:2] - states[start + horizon_steps, :2])))
        speeds.append(v)
    return np.asarray(gaps), np.asarray(speeds)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="thruxton")
    parser.add_argument("--horizons", type=float, nargs="+", default=[0.3, 0.6, 1.0, 2.0, 3.0])
    parser.add_argument("--stride", type=int, default=5)
    parser.add_argument("--max-steps", type=int, default=5000)
    parser.add_argument("--out", help="also write the figures as JSON here")
    args = parser.parse_args(argv)

    actions, states, outcome = driven_lap(args.track, args.max_steps)
    mean_speed = float(np.mean(states[:, 2]))
    print(
        f"pure-pursuit lap of {args.track} with the dynamic car: {len(actions)} steps, {outcome}, "
        f"mean speed {mean_speed * 3.6:.1f} km/h"
    )
    print(
        f"{'horizon s':>10} {'windows':>8} {'median m':>9} {'p95 m':>7} {'max m':>7}"
        "  (the paper's margin: 4.2 m)"
    )
    figures: dict[str, Any] = {
        "track": args.track,
        "steps": len(actions),
        "outcome": outcome,
        "horizons": {},
    }
    for horizon in args.horizons:
        steps = max(1, round(horizon / vehicle.CONTROL_PERIOD))
        gaps, _ = drift(actions, states, steps, args.stride)
        row = {
            "windows": len(gaps),
            "median_m": float(np.median(gaps)),
            "p95_m": float(np.percentile(gaps, 95)),
            "max_m": float(np.max(gaps)),
        }
        figures["horizons"][f"{horizon:g}"] = row
        print(
            f"{horizon:10.1f} {row['windows']:8d} {row['median_m']:9.2f} "
            f"{row['p95_m']:7.2f} {row['max_m']:7.2f}"
        )
    if args.out:
        with atomic_write(args.out, "w") as f:
            json.dump(figures, f, indent=2)
    return figures


if __name__ == "__main__":
    main()
