"""Env throughput: steps per second through ``gymnasium.make`` with the 192x144 camera.

Times are CPU time of the benchmarking thread (process CPU time for the vector env), best of
``--repeats`` runs: the machine is shared, and wall time would count other processes. Measures:
  1. the full env (``gymnasium.make("hjspar/Thruxton-v0")``, its default wrappers included),
     driven by SPAR's exploration actions, resetting when an episode ends;
  2. the same steps on the bare C++ race, timing physics (``Race.step``) and rendering
     (``Race.observe``) separately; Python's share is what the full env costs beyond both;
  3. the vector env (several cars stepped in C++, OpenMP over the machine's cores).

Usage: python bench/env_bench.py [--steps 20000] [--track thruxton] [--num-envs 4] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium
import numpy as np

import hjspar  # noqa: F401  (registers the env ids)
from hjspar._atomic import atomic_write
from hjspar.envs import RacingVectorEnv

TARGET_STEPS_PER_S = 5_000


def exploration_actions(count: int, seed: int = 0) -> np.ndarray:
    """SPAR's random exploration: uniform([-1, -0.125], [1, 1])."""
    rng = np.random.default_rng(seed)
    return rng.uniform([-1.0, -0.125], [1.0, 1.0], size=(count, 2)).astype(np.float32)


def bench_gym(
    track: str, actions: np.ndarray, antialias: bool = True, size: tuple[int, int] = (192, 144)
) -> tuple[float, int]:
    env = gymnasium.make(
        "hjspar/Racing-v0",
        track=track,
        camera_antialias=antialias,
        camera_width=size[0],
        camera_height=size[1],
    )
    env.reset(seed=0)
    episodes = 0
    start = time.thread_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episodes += 1
            env.reset()
    return time.thread_time() - start, episodes


def bench_split(track: str, actions: np.ndarray, size: tuple[int, int] = (192, 144)) -> dict[str, float]:
    env = gymnasium.make(
        "hjspar/Racing-v0", track=track, camera_width=size[0], camera_height=size[1]
    ).unwrapped
    env.reset(seed=0)  # the same seed and resets as bench_gym: the same episodes
    race = env.race
    h, w = env.camera_options.height, env.camera_options.width
    image = np.empty((h, w, 3), np.uint8)
    speed = np.empty(1, np.float32)
    state = np.empty(30, np.float32)
    physics = render = 0.0
    for a in actions:
        t0 = time.thread_time()
        result = race.step(float(a[0]), float(a[1]))
        t1 = time.thread_time()
        race.observe(image, speed, state)
        t2 = time.thread_time()
        physics += t1 - t0
        render += t2 - t1
        if result.terminated or result.truncated:
            env.reset()
    n = len(actions)
    return {"physics_us": 1e6 * physics / n, "render_us": 1e6 * render / n}


def bench_vector(track: str, actions: np.ndarray, num_envs: int, threads: int) -> tuple[float, float]:
    envs = RacingVectorEnv(num_envs=num_envs, track=track, num_threads=threads)
    envs.reset(seed=0)
    steps = max(1, len(actions) // num_envs)
    batch = np.resize(actions, (steps, num_envs, 2))
    wall, cpu = time.perf_counter(), time.process_time()
    for a in batch:
        envs.step(a)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return steps * num_envs / wall, steps * num_envs / cpu


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--track", default="thruxton")
    parser.add_argument("--num-envs", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", help="also write the figures as JSON here")
    args = parser.parse_args(argv)

    actions = exploration_actions(args.steps)
    bench_gym(args.track, actions[:500])  # warm-up: scene raster, caches
    total_s, episodes = min(bench_gym(args.track, actions) for _ in range(args.repeats))
    plain_s, _ = min(bench_gym(args.track, actions, antialias=False) for _ in range(args.repeats))
    splits = [bench_split(args.track, actions) for _ in range(args.repeats)]
    split = {key: min(s[key] for s in splits) for key in splits[0]}
    # Python's share, measured with an 8x8 camera so that rendering noise does not swamp it:
    # the full env minus the bare C++ step and observe, on the same episodes.
    tiny = (8, 8)
    tiny_s, _ = min(bench_gym(args.track, actions, size=tiny) for _ in range(args.repeats))
    tiny_splits = [bench_split(args.track, actions, size=tiny) for _ in range(args.repeats)]
    tiny_bare_us = min(t["physics_us"] + t["render_us"] for t in tiny_splits)
    per_step_us = 1e6 * total_s / args.steps
    python_us = 1e6 * tiny_s / args.steps - tiny_bare_us
    vector = {
        threads: max(bench_vector(args.track, actions, args.num_envs, threads) for _ in range(args.repeats))
        for threads in (1, 2)
    }
    figures = {
        "steps": args.steps,
        "episodes": episodes,
        "gym_steps_per_s": args.steps / total_s,
        "gym_steps_per_s_no_antialias": args.steps / plain_s,
        "per_step_us": per_step_us,
        **split,
        "python_us": python_us,
        "vector_envs": args.num_envs,
        "vector": {
            f"{t}_threads": {"steps_per_s_wall": w, "steps_per_cpu_s": c} for t, (w, c) in vector.items()
        },
    }
    rate = figures["gym_steps_per_s"]
    print(f"gymnasium.make('hjspar/Racing-v0', track={args.track!r}), 192x144 camera, {args.steps} steps")
    print(
        f"  {rate:10.0f} steps/s  ({per_step_us:.1f} us/step; target {TARGET_STEPS_PER_S}: "
        f"x{rate / TARGET_STEPS_PER_S:.2f}); {episodes} episodes"
    )
    print(f"  without camera antialiasing: {args.steps / plain_s:10.0f} steps/s")
    print(
        f"  split per step: physics {split['physics_us']:.1f} us, "
        f"rendering {split['render_us']:.1f} us, "
        f"Python (env, wrappers, info, resets) {python_us:.1f} us"
    )
    for threads, (wall, cpu) in vector.items():
        print(
            f"  vector env, {args.num_envs} cars stepped in C++ on {threads} thread(s): "
            f"{wall:8.0f} steps/s wall, {cpu:8.0f} steps per CPU second"
        )
    if args.out:
        with atomic_write(args.out, "w") as f:
            json.dump(figures, f, indent=2)
    return figures


if __name__ == "__main__":
    main()
