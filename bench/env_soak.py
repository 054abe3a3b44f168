"""Soak test: many random steps through the env (default a million), resetting on episode end.

Checks every observation and reward is finite and every info in range, and reports the
episodes, their endings and the CPU time. The issue's robustness requirement ("a million random
steps never crash the process"); too long for the unit tests.

Usage: python bench/env_soak.py [--steps 1000000] [--track thruxton] [--dynamics dynamic]
"""

from __future__ import annotations

import argparse
import collections
import time

import gymnasium
import numpy as np

import hjspar  # noqa: F401  (registers the env ids)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--track", default="thruxton")
    parser.add_argument("--dynamics", default="dynamic", choices=["dynamic", "kinematic"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    env = gymnasium.make("hjspar/Racing-v0", track=args.track, dynamics=args.dynamics)
    rng = np.random.default_rng(args.seed)
    endings: collections.Counter[str] = collections.Counter()
    env.reset(seed=args.seed)
    start = time.process_time()
    for step in range(args.steps):
        # Half uniform on the whole action box, half SPAR's exploration (drives, crashes).
        low = (-1.0, -1.0) if (step // 5000) % 2 == 0 else (-1.0, -0.125)
        obs, reward, terminated, truncated, info = env.step(rng.uniform(low, (1.0, 1.0)))
        if not (np.isfinite(reward) and np.all(np.isfinite(obs["state"]))):
            raise AssertionError(f"step {step}: non-finite reward or state")
        if not (0 <= info["corners_off"] <= 4 and np.all(np.isfinite(info["state"]))):
            raise AssertionError(f"step {step}: info out of range: {info}")
        if terminated or truncated:
            endings[info["termination"] if terminated else "truncated"] += 1
            env.reset()
    cpu = time.process_time() - start
    print(f"{args.steps} random steps on {args.track} ({args.dynamics}): no crash, all finite")
    print(f"  {sum(endings.values())} episodes: {dict(endings)}")
    print(f"  {cpu:.0f} CPU s, {args.steps / cpu:.0f} steps per CPU second")


if __name__ == "__main__":
    main()
