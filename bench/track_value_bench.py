"""Cost of the circuit value lookup: ``python bench/track_value_bench.py VALUE.hjv``.

Times batched queries (value; value + gradient + control) at random on-track states, and a
single-state query through Python, on one thread and on all.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hjspar._native import core
from hjspar.track_value import load_track_value
from hjspar.verify import random_states_above


def best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("value")
    p.add_argument("--states", type=int, default=100_000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    value = load_track_value(args.value)
    states = random_states_above(value, -np.inf, args.states, np.random.default_rng(0))
    print(f"{value!r}; {args.states:,} random on-track states")
    for threads in (1, core.max_threads()):
        core.set_threads(threads)
        t_value = best_of(lambda: value.interpolate(states), args.repeats)
        t_query = best_of(lambda: value.query(states), args.repeats)
        print(
            f"  {threads} thread(s): value {1e6 * t_value / args.states:.3f} us/state, "
            f"value + gradient + control {1e6 * t_query / args.states:.3f} us/state"
        )
    one = states[:1]
    t_one = best_of(lambda: value.query(one), 200)
    print(f"  one state through Python (call overhead included): {1e6 * t_one:.1f} us")


if __name__ == "__main__":
    main()
