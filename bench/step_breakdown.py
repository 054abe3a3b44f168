"""Where a training step's time goes, A/B across source trees: wall ms per step of each piece.

``bench/train_bench.py`` gives steps/s and times the pieces alone; ``bench/update_bench.py`` times
``SPAR.update`` alone on a synthetic buffer. This times the pieces inside a real overlapped run
(Thruxton, cold ``spar_cold`` preset, each tree's own ``bench/train_bench.py`` settings), so that
a difference of steps/s between two trees reads as a difference of one piece:
- ``act``: the performance policy's action (SAC's actor, once per step);
- ``decide``: the safety layer on it (SPAR's test, and its safety action when it intervenes);
- ``sample``: drawing the minibatch;
- ``update``: the learner's update (critics, actors, targets);
- ``env``: what the trainer spends sending the action to the env worker and collecting its
  reply (the step and the encode run in the worker meanwhile);
- ``other``: the rest of the step (storing the transition, episode bookkeeping, the trainer).

Each tree runs in a child process of its own (``cd TREE``, ``PYTHONPATH=TREE/python``, one torch
thread), the trees alternated ``--rounds`` times so that a slow spell of the machine hits each;
the median of each figure over a tree's rounds is reported with the ratio of the first tree's
wall time per step to each tree's (its speed relative to the first). Run it on a quiet machine.

A tree is ``PATH`` or ``PATH:KEY=VALUE,...`` with SPARConfig fields for that tree, passed as
``train_bench.py --spar`` settings (e.g. ``/work/main:safety_actor=deterministic,safety_critic=residual``).

Usage: python bench/step_breakdown.py TREE [TREE ...] [--steps 1500] [--warmup 300] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from hjspar._atomic import atomic_write

PIECES = ("act", "decide", "sample", "update", "env", "other")

CHILD = r"""
import argparse, functools, json, sys, tempfile, time
from collections import defaultdict
from pathlib import Path
sys.path.insert(0, "bench")
import train_bench
from hjspar.training import Trainer

settings, steps, warmup = json.loads(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
args = argparse.Namespace(track="thruxton", device="cpu", threads=1, spar=settings)
config = train_bench.bench_config("spar_cold", args, warmup + steps, warmup, True)
seconds = defaultdict(float)

def timed(owner, name, piece):
    method = getattr(owner, name)
    @functools.wraps(method)
    def wrapper(*a, **k):
        start = time.perf_counter()
        try:
            return method(*a, **k)
        finally:
            seconds[piece] += time.perf_counter() - start
    setattr(owner, name, wrapper)

with tempfile.TemporaryDirectory() as tmp:
    trainer = Trainer(config, Path(tmp) / "run", progress=False)
    trainer.run(until=warmup)
    learner = trainer.learner
    timed(getattr(learner, "performance", learner), "act_features", "act")  # SAC's actor, once
    timed(learner, "decide", "decide")
    timed(learner, "update", "update")
    timed(trainer.buffer, "sample", "sample")
    timed(trainer.env, "step_async", "env")
    timed(trainer.env, "step_wait", "env")
    end = {}

    def stop_clock(t):
        # at the last step: the evaluation lap that ends every run is not per-step work
        if t.step == warmup + steps:
            end.update(seconds, wall=time.perf_counter(), cpu=time.process_time())

    wall, cpu = time.perf_counter(), time.process_time()
    trainer.run(on_step=stop_clock)
    trainer.close()
wall, cpu = end.pop("wall") - wall, end.pop("cpu") - cpu
result = {k: v / steps * 1e3 for k, v in end.items()}
result["other"] = wall / steps * 1e3 - sum(result.values())
result.update(wall=wall / steps * 1e3, cpu=cpu / steps * 1e3)
print(json.dumps(result))
"""


def parse_tree(spec: str) -> tuple[Path, list[str]]:
    path, _, settings = spec.partition(":")
    items = [s for s in settings.split(",") if s]
    for item in items:
        if "=" not in item:
            raise SystemExit(f"step_breakdown: {spec!r}: expected PATH or PATH:KEY=VALUE,...")
    if not (Path(path) / "bench" / "train_bench.py").is_file():
        raise SystemExit(f"step_breakdown: {path}: not a source tree (no bench/train_bench.py)")
    return Path(path), items


def time_pieces(tree: Path, settings: list[str], steps: int, warmup: int) -> dict[str, float]:
    """Wall ms per step of each piece (and the whole step's wall and CPU ms) in one child."""
    env = dict(os.environ, PYTHONPATH=str(tree / "python"), OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(settings), str(steps), str(warmup)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"step_breakdown: {tree}: the child failed: {last}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("trees", nargs="+", help="PATH or PATH:KEY=VALUE,... (the first is the baseline)")
    p.add_argument("--steps", type=int, default=1500, help="timed steps per child")
    p.add_argument("--warmup", type=int, default=300, help="untimed random steps first")
    p.add_argument("--rounds", type=int, default=3, help="children per tree, the trees alternated")
    p.add_argument("--out", type=Path, help="also write the figures as JSON")
    args = p.parse_args()
    trees = [parse_tree(spec) for spec in args.trees]
    runs: list[list[dict[str, float]]] = [[] for _ in trees]
    for _ in range(args.rounds):
        for i, (tree, settings) in enumerate(trees):
            runs[i].append(time_pieces(tree, settings, args.steps, args.warmup))
    figures = (*PIECES, "wall", "cpu")
    medians = [{k: float(np.median([r.get(k, 0.0) for r in rs])) for k in figures} for rs in runs]
    results = []
    for spec, rs, median in zip(args.trees, runs, medians, strict=True):
        walls = "/".join(f"{r['wall']:.2f}" for r in rs)
        pieces = ", ".join(f"{k} {median[k]:.2f}" for k in PIECES)
        print(
            f"{spec}: {median['wall']:.2f} ms/step wall (median of {walls}), "
            f"{medians[0]['wall'] / median['wall']:.2f}x the first tree's speed; {pieces}"
        )
        results.append({"tree": spec, **median, "wall_runs": [r["wall"] for r in rs]})
    if args.out is not None:
        with atomic_write(args.out, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
