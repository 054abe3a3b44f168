"""Compares two ``hjspar-solve`` outputs of the same plan: the largest value difference, in metres
and in float32 ulps (of the baseline's value, or of 1 m where the value is smaller: near the
zero level an ulp of the value itself says nothing), and whether every segment took the same
steps to the same stop. (The files hold no solve times, so that a re-solve reproduces a file's
SHA-256: take the times from ``hjspar-solve``'s log, a line per segment and the total.)

Used to check that a faster solver gives today's values (issue 18):

    PYTHONPATH=python python bench/compare_track_values.py BASELINE.hjv NEW.hjv
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from hjspar.track_value import TrackValue, load_track_value


def compare(baseline: TrackValue, new: TrackValue) -> str:
    if [s.to_dict() for s in baseline.segments] != [s.to_dict() for s in new.segments]:
        raise ValueError("the two files hold different segment plans")
    worst = worst_ulps = 0.0
    differ = total = 0
    for a, b in zip(baseline.values, new.values, strict=True):
        d = np.abs(a.astype(np.float64) - b.astype(np.float64))
        worst = max(worst, float(d.max()))
        worst_ulps = max(worst_ulps, float((d / np.spacing(np.maximum(np.abs(a), np.float32(1)))).max()))
        differ += int(np.count_nonzero(d))
        total += d.size
    same_stops = [(i.get("steps"), i.get("stop_reason")) for i in baseline.solve_info] == [
        (i.get("steps"), i.get("stop_reason")) for i in new.solve_info
    ]
    return "\n".join(
        [
            f"segments {len(baseline.values)}, nodes {total:,}: {differ:,} differ",
            f"max |dV| {worst:.3g} m ({worst_ulps:.0f} float32 ulp of max(|V|, 1 m))",
            f"same steps and stop reason in every segment: {'yes' if same_stops else 'NO'}",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("baseline", help="value file from the baseline solver")
    p.add_argument("new", help="value file from the solver under test")
    args = p.parse_args(argv)
    try:
        print(compare(load_track_value(args.baseline), load_track_value(args.new)))
    except ValueError as err:
        print(f"compare_track_values: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
