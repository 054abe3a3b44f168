"""``hjspar-solve TRACK.csv -o OUT.hjv``: the safety value of a whole circuit, segment by segment."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from hjspar._native import core
from hjspar.disturbance import parse_disturbance
from hjspar.segments import PRESETS, SolveParams
from hjspar.track import Track
from hjspar.track_solve import check_memory, check_output, make_plan, parse_size, solve_track

# CLI flag -> SolveParams field, for the parameters a preset sets and a user may override.
_OVERRIDES = {
    "cell_size": (float, "grid spacing in x and y, metres"),
    "speed_max": (float, "top of the speed axis, m/s"),
    "speed_nodes": (int, "nodes on the speed axis"),
    "heading_nodes": (int, "nodes on the heading axis"),
    "core_length": (float, "target length of each segment's core, metres"),
    "overlap": (float, "downstream overlap, metres (default: the stopping distance at top speed)"),
    "upstream": (float, "track before each core on its grid, metres"),
    "lateral_margin": (float, "grid beyond the track's edges, metres"),
    "accuracy": (str, "solver preset: low, medium, high, very_high"),
    "horizon": (float, "look-back horizon in seconds (default: solve to convergence)"),
    "convergence_tolerance": (float, "stop when max |dV/dt| < this (m/s)"),
    "wheelbase": (float, "nominal model wheelbase L, metres"),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hjspar-solve",
        description=(
            "Compute the HJ safety value V(x, y, v, psi) of the paper's kinematic car over a whole "
            "race track (TUM racetrack-database CSV), segment by segment. Resumable: rerun the same "
            "command after an interruption and it continues with the missing segments."
        ),
    )
    p.add_argument("track", type=Path, help="track CSV (x_m, y_m, w_tr_right_m, w_tr_left_m)")
    p.add_argument("-o", "--output", type=Path, help="output value file (default: TRACK with .hjv)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="default", help="resolution preset")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1: OpenMP threads)")
    p.add_argument("--threads", type=int, help="OpenMP threads in total (default: all cores)")
    p.add_argument(
        "--max-memory",
        help="refuse a plan needing more than this, e.g. 8G (default: the memory available now, "
        "or the cgroup limit where lower)",
    )
    p.add_argument("--ray-address", help="run segments as Ray tasks on this cluster (e.g. auto)")
    p.add_argument("--fresh", action="store_true", help="discard a partial earlier run of OUTPUT")
    p.add_argument("--dry-run", action="store_true", help="print the plan and stop")
    p.add_argument("--accel-min", type=float, help="nominal braking bound, m/s^2 (negative)")
    p.add_argument("--accel-max", type=float, help="nominal throttle bound, m/s^2")
    p.add_argument("--steer-max", type=float, help="nominal full-lock front wheel angle, rad")
    p.add_argument(
        "--disturbance",
        metavar="FILE_OR_BOUNDS",
        help="solve against a bounded disturbance (a robust value): a JSON file (bench/model_gap.py "
        "--bounds-out) or inline bounds, e.g. accel=0.5,yaw_rate=0.1,lateral_velocity=0.3 (each b "
        "for [-b, b], or lo:hi; *_per_speed for growth per m/s); recorded in the value file",
    )
    for name, (kind, text) in _OVERRIDES.items():
        p.add_argument("--" + name.replace("_", "-"), type=kind, help=text)
    return p


def params_from_args(args: argparse.Namespace) -> SolveParams:
    changes = {k: getattr(args, k) for k in _OVERRIDES if getattr(args, k) is not None}
    base = PRESETS[args.preset]
    lo, hi = base.accel_bounds
    if args.accel_min is not None or args.accel_max is not None:
        changes["accel_bounds"] = (
            args.accel_min if args.accel_min is not None else lo,
            args.accel_max if args.accel_max is not None else hi,
        )
    if args.steer_max is not None:
        changes["steer_bounds"] = (-args.steer_max, args.steer_max)
    if changes:
        changes["preset"] = f"{args.preset}+custom"
    if args.disturbance is not None:  # recorded on its own, beside the preset
        changes["disturbance"] = parse_disturbance(args.disturbance)
    return dataclasses.replace(base, **changes)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.threads is not None:
            if args.threads < 1:
                raise ValueError("--threads must be >= 1")
            core.set_threads(args.threads)
        params = params_from_args(args)
        track = Track.from_csv(args.track)
        out = args.output or args.track.with_suffix(".hjv")
        max_memory = parse_size(args.max_memory) if args.max_memory else None
        if args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
        check_output(out)  # before anything is solved, and on a dry run too
        plan = make_plan(track, params)
        print(plan.describe(args.workers, core.max_threads()), file=sys.stderr, flush=True)
        check_memory(plan, args.workers, max_memory)
        if args.dry_run:
            return 0
        start = time.perf_counter()
        value = solve_track(
            plan,
            out,
            workers=args.workers,
            ray_address=args.ray_address,
            fresh=args.fresh,
            max_memory=max_memory,
        )
    except KeyboardInterrupt:
        print(
            "\ninterrupted: finished segments are kept; rerun the same command to continue",
            file=sys.stderr,
        )
        return 130
    except (ValueError, OSError, RuntimeError) as err:
        print(f"hjspar-solve: error: {err}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    print(f"wrote {out}: {value!r} in {elapsed:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
