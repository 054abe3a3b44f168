"""Instructions per SPAR (or SAC) update, counted by valgrind's callgrind: a figure that does not
depend on what else the machine runs, to compare two trees side by side on a shared machine.

Runs itself twice under ``valgrind --tool=callgrind`` (setup only, then setup and ``--updates``
updates on one replay minibatch) and prints the difference per update. The tree measured is the
one on ``PYTHONPATH``; the script uses only API that SPAR has had throughout (``SPAR()``,
``ReplayBuffer.add``/``sample``, ``update(batch, step)``).

Usage: PYTHONPATH=python python bench/update_instructions.py [--agent spar|sac] [--updates 40]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile


def workload(agent: str, updates: int) -> None:
    import numpy as np
    import torch

    from hjspar.agents import SAC, SPAR
    from hjspar.training.replay import ReplayBuffer

    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(1024, 33, 2, seed=0)
    for i in range(1024):
        buffer.add(
            rng.normal(size=33), rng.uniform(-1, 1, 2), 1.0, rng.normal(size=33), i % 50 == 0, 3.0, 2.0
        )
    learner = SPAR() if agent == "spar" else SAC()
    batch = buffer.sample(256)
    # SAC's update took no step before the learner protocol: call it as each tree's can
    update = (lambda: learner.update(batch, 1000)) if agent == "spar" else (lambda: learner.update(batch))
    update()  # optimizer state allocated: every counted update is a steady one
    for _ in range(updates):
        update()


def count(agent: str, updates: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "callgrind.out")
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, __file__,
             "--run", "--agent", agent, "--updates", str(updates)],
            check=True, capture_output=True,
        )  # fmt: skip
        with open(out) as f:
            summary = re.search(r"^summary:\s+(\d+)", f.read(), re.MULTILINE)
        assert summary is not None, "callgrind wrote no summary"
        return int(summary.group(1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--agent", choices=("spar", "sac"), default="spar")
    p.add_argument("--updates", type=int, default=40)
    p.add_argument("--run", action="store_true", help=argparse.SUPPRESS)  # the workload itself
    args = p.parse_args()
    if args.run:
        workload(args.agent, args.updates)
        return
    base, full = count(args.agent, 0), count(args.agent, args.updates)
    print(f"{args.agent}: {(full - base) / args.updates / 1e6:.2f} M instructions per update "
          f"({args.updates} updates, batch 256, 1 thread)")  # fmt: skip


if __name__ == "__main__":
    main()
