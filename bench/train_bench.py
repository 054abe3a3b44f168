"""Training throughput: environment steps per second including every update, SAC and SPAR.

Each agent trains on Thruxton through the real ``Trainer`` (192x144 camera, SPAR crop, frozen
VAE encode per frame, replay of features, one batch-256 update per step after the warm-up).
The warm-up steps fill the buffer untimed; then ``--steps`` steps with updates are timed by wall
clock and by the main process's CPU time. Evaluation, the final laps and checkpoints are pushed
out of the timed window (they are not per-step work): the clock stops at the last timed step,
before the evaluation lap that ends every run since 35ca7f5 (its length depends on how the cold
agent happens to drive). Each agent runs in two modes, serial
(``overlap_env_step=False``: env step, encode and update one after the other on one core) and
overlapped (the default: the env step and the encode run in the env worker process during the
update), alternated ``--repeats`` times so that a slow spell of a shared machine hits both; the
median is reported with every run. A breakdown times the pieces alone (CPU time).
The VAE is randomly initialised: its cost does not depend on its weights. Every SPAR preset
runs cold (``warm_start=False``): the warm start changes weights, not cost. ``--spar KEY=VALUE``
sets SPARConfig fields of every SPAR preset benchmarked (e.g. ``safety_actor=deterministic
safety_critic=residual``, the network kinds of the single-head SPAR before issue 14), so that the
cost of a network choice is measured apart from the code around it.

Usage: python bench/train_bench.py [--steps 2000] [--warmup 500] [--repeats 3] [--threads 1]
       [--agents sac spar_cold] [--spar KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hjspar._atomic import atomic_write
from hjspar.agents.spar import SPARConfig
from hjspar.training import TrainConfig, Trainer, preset
from hjspar.training.config import PRESETS
from hjspar.training.trainer import make_env

TARGET_STEPS_PER_S = 150.0


def timed(fn, repeats: int) -> float:
    """CPU milliseconds of this process per call, after a few untimed calls."""
    for _ in range(5):
        fn()
    start = time.process_time()
    for _ in range(repeats):
        fn()
    return (time.process_time() - start) / repeats * 1e3


def spar_overrides(settings: list[str]) -> dict[str, object]:
    """``KEY=VALUE`` strings -> SPARConfig fields, each VALUE parsed as JSON where it parses (numbers,
    true/false) and kept as a string otherwise."""
    known = {f.name for f in dataclasses.fields(SPARConfig)}
    overrides: dict[str, object] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or key not in known:
            raise SystemExit(f"train_bench: --spar {item!r}: expected KEY=VALUE, KEY one of {sorted(known)}")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return overrides


def bench_config(name: str, args: argparse.Namespace, steps: int, warmup: int, overlap: bool) -> TrainConfig:
    """The agent's preset with evaluation, checkpoints and logs pushed out of the timed steps (SPAR
    cold, with the ``--spar`` settings)."""
    spar = dataclasses.replace(PRESETS[name].get("spar") or SPARConfig(), **spar_overrides(args.spar))
    return preset(
        name,
        track=args.track,
        steps=steps,
        warmup_steps=warmup,
        random_steps=warmup,  # the timed steps are the learner's own (SPAR's release waits 5,000)
        eval_interval=10**9,
        final_laps=0,  # the laps that end a run are not per-step work (nor in trees before them)
        checkpoint_interval=10**9,
        log_interval=10**9,
        device=args.device,
        torch_threads=args.threads,
        overlap_env_step=overlap,
        warm_start=False,
        spar=spar,
    )


def bench_agent(name: str, args: argparse.Namespace, overlap: bool) -> dict[str, float]:
    config = bench_config(name, args, args.warmup + args.steps, args.warmup, overlap)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(config, Path(tmp) / "run", progress=False)
        trainer.run(until=args.warmup)
        end: list[float] = []

        def stop_clock(t: Trainer) -> None:
            # at the last step: the evaluation that ends every run comes after it, not per step
            if t.step == config.steps:
                end.extend((time.perf_counter(), time.process_time()))

        wall, cpu = time.perf_counter(), time.process_time()
        status = trainer.run(on_step=stop_clock)
        trainer.close()
        if not end:  # Ctrl-C: the trainer stopped (and saved) before the last timed step
            raise KeyboardInterrupt(f"{name}: {status} at step {trainer.step} of {config.steps}")
        wall, cpu = end[0] - wall, end[1] - cpu
    return {"steps_per_s_wall": args.steps / wall, "steps_per_s_cpu": args.steps / cpu}


def breakdown(name: str, args: argparse.Namespace) -> dict[str, float]:
    """CPU milliseconds of the pieces of a step, each alone: encode, update, env step."""
    config = bench_config(name, args, steps=1000, warmup=300, overlap=False)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(config, Path(tmp) / "run", progress=False)
        trainer.run(until=300)
        batch = trainer.buffer.sample(config.sac.batch_size, trainer.device)
        update_ms = timed(lambda: trainer.learner.update(batch, trainer.step), 100)
        env = make_env(config, "train")
        frame, _ = env.reset(seed=0)

        def env_step() -> None:
            _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
            if terminated or truncated:
                env.reset()

        pieces = {
            "encode_ms": timed(lambda: trainer.features.observation(frame), 100),
            "update_ms": update_ms,
            "env_step_ms": timed(env_step, 100),
        }
        env.close()
        trainer.close()
    return pieces


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=2000, help="timed steps per agent and run")
    p.add_argument("--warmup", type=int, default=500, help="untimed random steps first")
    p.add_argument(
        "--repeats", type=int, default=3, help="runs of each mode, alternated; the median is reported"
    )
    p.add_argument("--track", default="thruxton")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.add_argument("--device", default="auto")
    p.add_argument("--agents", nargs="+", default=["sac", "spar_cold"])
    p.add_argument(
        "--spar", nargs="*", default=[], metavar="KEY=VALUE", help="SPARConfig fields of every SPAR preset"
    )
    p.add_argument("--out", type=Path, help="also write the figures as JSON")
    args = p.parse_args()
    results: dict[str, dict[str, float]] = {}
    print(
        f"torch {torch.__version__}, device {args.device}, {args.threads} thread(s), target "
        f"{TARGET_STEPS_PER_S:.0f} steps/s, median of {args.repeats} runs of {args.steps} steps"
        + (f"; SPAR settings {' '.join(args.spar)}" if args.spar else "")
    )
    for name in args.agents:
        pieces = breakdown(name, args)
        runs: dict[bool, list[dict[str, float]]] = {False: [], True: []}
        for _ in range(args.repeats):
            for overlap in (False, True):  # alternated, so that a slow spell of the machine hits both
                runs[overlap].append(bench_agent(name, args, overlap))
        for overlap, measured in runs.items():
            walls = sorted(r["steps_per_s_wall"] for r in measured)
            wall = float(np.median(walls))
            cpu = float(np.median([r["steps_per_s_cpu"] for r in measured]))
            results[f"{name}{'' if overlap else '_serial'}"] = {
                "steps_per_s_wall": wall,
                "steps_per_s_wall_runs": walls,
                "steps_per_s_cpu": cpu,
                **pieces,
            }
            mode = "overlapped" if overlap else "serial"
            spread = "/".join(f"{w:.0f}" for w in walls)
            print(
                f"{name:>10} {mode:>10}: {wall:6.1f} steps/s wall ({wall / TARGET_STEPS_PER_S:.2f}x target; "
                f"runs {spread}), {cpu:6.1f} steps per main-process CPU second"
            )
        print(
            f"{'':>10} {'alone':>10}:  encode {pieces['encode_ms']:.2f} ms, "
            f"update {pieces['update_ms']:.2f} ms, env step {pieces['env_step_ms']:.2f} ms (CPU time)"
        )
    if args.out is not None:
        with atomic_write(args.out, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt as err:
        raise SystemExit(f"train_bench: interrupted{f' ({err})' if str(err) else ''}; no figures") from None
