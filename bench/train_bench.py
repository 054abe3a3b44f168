"""Training throughput: environment steps per second including every update, SAC and SPAR.

Each agent trains on Thruxton through the real ``Trainer`` (192x144 camera, SPAR crop, frozen
VAE encode per frame, replay of features, one batch-256 update per step after the warm-up).
The warm-up steps fill the buffer untimed; then ``--steps`` steps with updates are timed by wall
clock and by this process's CPU time (the machine may be shared: CPU time counts only our work,
with ``--threads 1`` close to what one quiet core gives). A breakdown times the pieces alone (CPU time).
Evaluation and checkpoints are pushed out of the timed window (they are not per-step work).
Each agent runs twice, serial (``overlap_env_step=False``: env step, encode, update one after
the other on one core) and overlapped (the default: the env step and the encode run in a helper
thread during the update), so the second core's share is measured side by side.
The VAE is randomly initialised: its cost does not depend on its weights. SPAR runs cold
(``spar_cold``): the warm start changes weights, not cost.

Usage: python bench/train_bench.py [--steps 2000] [--warmup 500] [--threads 1] [--device auto]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hjspar._atomic import atomic_write
from hjspar.training import Trainer, preset

TARGET_STEPS_PER_S = 150.0


def timed(fn, repeats: int) -> float:
    """CPU milliseconds of this process per call, after a few untimed calls."""
    for _ in range(5):
        fn()
    start = time.process_time()
    for _ in range(repeats):
        fn()
    return (time.process_time() - start) / repeats * 1e3


def bench_agent(name: str, args: argparse.Namespace, overlap: bool) -> dict[str, float]:
    total = args.warmup + args.steps
    config = preset(
        name,
        track=args.track,
        steps=total,
        warmup_steps=args.warmup,
        eval_interval=10**9,
        checkpoint_interval=10**9,
        log_interval=10**9,
        device=args.device,
        torch_threads=args.threads,
        overlap_env_step=overlap,
    )
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(config, Path(tmp) / "run", progress=False)
        trainer.run(until=args.warmup)
        wall, cpu = time.perf_counter(), time.process_time()
        trainer.run()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu

        frame = trainer.env.unwrapped._observe()
        batch = trainer.buffer.sample(config.sac.batch_size, trainer.device)
        if name == "sac":
            update_ms = timed(lambda: trainer.learner.update(batch), 100)
        else:
            update_ms = timed(lambda: trainer.learner.update(batch, trainer.step), 100)
        breakdown = {
            "encode_ms": timed(lambda: trainer.features.observation(frame), 100),
            "update_ms": update_ms,
            "env_step_ms": timed(
                lambda: (
                    trainer.env.step(np.zeros(2, np.float32))
                    if not trainer.env.unwrapped._done
                    else trainer.env.reset()
                ),
                100,
            ),
        }
        trainer.close()
    return {
        "steps_per_s_wall": args.steps / wall,
        "steps_per_s_cpu": args.steps / cpu,
        **breakdown,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=2000, help="timed steps per agent")
    p.add_argument("--warmup", type=int, default=500, help="untimed random steps first")
    p.add_argument("--track", default="thruxton")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.add_argument("--device", default="auto")
    p.add_argument("--agents", nargs="+", default=["sac", "spar_cold"])
    p.add_argument("--out", type=Path, help="also write the figures as JSON")
    args = p.parse_args()
    results = {}
    print(
        f"torch {torch.__version__}, device {args.device}, {args.threads} thread(s), target "
        f"{TARGET_STEPS_PER_S:.0f} steps/s"
    )
    for name in args.agents:
        for overlap in (False, True):
            r = bench_agent(name, args, overlap)
            results[f"{name}{'' if overlap else '_serial'}"] = r
            wall, cpu = r["steps_per_s_wall"], r["steps_per_s_cpu"]
            mode = "overlapped" if overlap else "serial"
            print(
                f"{name:>10} {mode:>10}: {wall:6.1f} steps/s wall ({wall / TARGET_STEPS_PER_S:.2f}x target), "
                f"{cpu:6.1f} steps per process-CPU-second | encode {r['encode_ms']:.2f} ms, "
                f"update {r['update_ms']:.2f} ms, env step {r['env_step_ms']:.2f} ms"
            )
    if args.out is not None:
        with atomic_write(args.out, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
