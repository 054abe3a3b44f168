"""Accuracy of circuit values against a fine solve of one segment.

``python bench/preset_accuracy.py TRACK.csv --s 3505 --values coarse.hjv default.hjv``
solves the segment (of the default plan) that holds arc length s at the fine preset's
resolution (first order by default), then compares each value file with it at random on-track
states of that segment's core: median and 90th-percentile |dV| and sign agreement.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import hjspar
from hjspar.segments import PRESETS, plan_segments, segment_l
from hjspar.track_value import load_track_value
from hjspar.verify import random_states_above


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("track")
    p.add_argument("--s", type=float, required=True, help="arc length inside the segment to check")
    p.add_argument("--values", nargs="+", required=True, help="value files to compare")
    p.add_argument("--accuracy", default="low", help="solver preset of the reference")
    p.add_argument("--states", type=int, default=5000)
    args = p.parse_args()
    track = hjspar.Track.from_csv(args.track)
    fine = dataclasses.replace(
        PRESETS["fine"], core_length=PRESETS["default"].core_length, accuracy=args.accuracy
    )
    segments = plan_segments(track, fine)
    seg = next(sg for sg in segments if sg.s_begin <= args.s % track.length < sg.s_end)
    start = time.perf_counter()
    reference = hjspar.solve(fine.settings, fine.dynamics, seg.grid, segment_l(track, seg))
    print(
        f"reference: segment {seg.index} [{seg.s_begin:.0f}, {seg.s_end:.0f}) m, grid {seg.grid.shape}, "
        f"{seg.grid.size / 1e6:.1f} M cells, {reference.info.stop_reason} "
        f"at {reference.info.final_time:.2f} s "
        f"in {time.perf_counter() - start:.0f} s"
    )
    values = [load_track_value(v) for v in args.values]
    states = random_states_above(values[0], -np.inf, 40 * args.states, np.random.default_rng(2))
    s = track.project(states[:, :2]).s
    states = states[(s >= seg.s_begin) & (s < seg.s_end)][: args.states]
    ref = reference.interpolate(seg.to_local(states))
    keep = np.isfinite(ref)
    states, ref = states[keep], ref[keep]
    for name, value in zip(args.values, values, strict=True):
        v = value.interpolate(states)
        err = np.abs(v - ref)
        print(
            f"{name}: {len(states)} states, median |dV| {np.median(err):.2f} m, "
            f"90th percentile {np.quantile(err, 0.9):.2f} m, sign agreement "
            f"{100 * np.mean(np.sign(v) == np.sign(ref)):.1f}%"
        )


if __name__ == "__main__":
    main()
