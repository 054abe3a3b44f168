"""SPAR's update alone, A/B across source trees: CPU milliseconds per batch-256 update.

``bench/train_bench.py`` times whole training steps, whose cost also depends on how the cold agent
happens to drive (episode resets, interventions), so two trees' steps/s differ by more than their
code does on a busy machine. This times only ``SPAR.update`` on one fixed synthetic replay buffer
(3,000 random transitions, identical across trees), in a child process per tree, the trees
alternated ``--rounds`` times so that a slow spell of the machine hits each; it reports each
tree's median and its ratio to the first tree's, and the floating-point work of one update
(``torch.utils.flop_counter``: the matrix products, which set most of its cost), so that a
difference of speed reads as more arithmetic or as slower code.

A tree is ``PATH`` (a checkout with its built ``_core``) or ``PATH:KEY=VALUE,...`` with SPARConfig
fields for that tree (e.g. ``/work/main:safety_actor=deterministic,safety_critic=residual``).

Usage: python bench/update_bench.py TREE [TREE ...] [--updates 200] [--rounds 6] [--out F.json]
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

CHILD = r"""
import json, sys, time
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode
from hjspar.agents.spar import SPAR, SPARConfig
from hjspar.training.replay import ReplayBuffer

torch.set_num_threads(1)
torch.manual_seed(0)
settings, updates = json.loads(sys.argv[1]), int(sys.argv[2])
rng = np.random.default_rng(0)
buffer = ReplayBuffer(5000, 33, 2)
for _ in range(3000):
    obs, next_obs = rng.normal(size=(2, 33)).astype(np.float32)
    buffer.add(obs, rng.uniform(-1, 1, 2).astype(np.float32), 0.1, next_obs, False, 3.0, 3.0)
agent = SPAR(SPARConfig(**settings))
batches = [buffer.sample(256) for _ in range(updates)]
for batch in batches[:20]:
    agent.update(batch, 10_000)
start = time.process_time()
for batch in batches:
    agent.update(batch, 10_000)
ms = (time.process_time() - start) / updates * 1e3
with FlopCounterMode(display=False) as flops:
    agent.update(batches[0], 10_000)
print(json.dumps([ms, flops.get_total_flops() / 1e6]))
"""


def parse_tree(spec: str) -> tuple[Path, dict[str, object]]:
    path, _, settings = spec.partition(":")
    overrides: dict[str, object] = {}
    for item in filter(None, settings.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"update_bench: {spec!r}: expected PATH or PATH:KEY=VALUE,...")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    if not (Path(path) / "python" / "hjspar").is_dir():
        raise SystemExit(f"update_bench: {path}: not a source tree (no python/hjspar)")
    return Path(path), overrides


def time_updates(tree: Path, settings: dict[str, object], updates: int) -> tuple[float, float]:
    """(CPU ms per update, MFLOP per update) of one child."""
    env = dict(os.environ, PYTHONPATH=str(tree / "python"), OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(settings), str(updates)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise SystemExit(f"update_bench: {tree}: the child failed: {out.stderr.strip().splitlines()[-1]}")
    ms, mflop = json.loads(out.stdout.strip().splitlines()[-1])
    return float(ms), float(mflop)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("trees", nargs="+", help="PATH or PATH:KEY=VALUE,... (the first is the baseline)")
    p.add_argument("--updates", type=int, default=200, help="timed updates per child")
    p.add_argument("--rounds", type=int, default=6, help="children per tree, the trees alternated")
    p.add_argument("--out", type=Path, help="also write the figures as JSON")
    args = p.parse_args()
    trees = [parse_tree(spec) for spec in args.trees]
    times: list[list[float]] = [[] for _ in trees]
    mflops = [0.0 for _ in trees]
    for _ in range(args.rounds):
        for i, (tree, settings) in enumerate(trees):
            ms, mflops[i] = time_updates(tree, settings, args.updates)
            times[i].append(ms)
    medians = [float(np.median(t)) for t in times]
    results = []
    for spec, t, median, mflop in zip(args.trees, times, medians, mflops, strict=True):
        runs = "/".join(f"{x:.2f}" for x in t)
        speed = medians[0] / median
        print(
            f"{spec}: update {median:.2f} ms (median of {runs}), {speed:.2f}x the first tree's speed; "
            f"{mflop:.1f} MFLOP per update ({mflop / mflops[0]:.2f}x the first's), "
            f"{mflop / median:.1f} GFLOP/s"
        )
        results.append({"tree": spec, "update_ms": median, "update_ms_runs": t, "update_mflop": mflop})
    if args.out is not None:
        with atomic_write(args.out, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
