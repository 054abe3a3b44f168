"""``hjspar-sweep``: SafeRandom over safety margins (the paper's Fig. 7), and Random."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from hjspar._atomic import atomic_write, check_writable_dir
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.experiments.margin_sweep import (
    SweepConfig,
    SweepRun,
    parse_margins,
    plot_sweep,
    run_sweep,
    summary_table,
)
from hjspar.experiments.provenance import git_commit, provenance
from hjspar.track_value import check_track_value_file

DEFAULT_MARGINS = "none,0,1,2,3,3.2,3.8,4.2,4.6,5"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hjspar-sweep",
        description=(
            "Evaluate SafeRandom (random actions inside the HJ shield) at several safety margins, "
            "one lap from the start line per seed, and Random (margin 'none'). Writes DIR/sweep.csv, "
            "DIR/sweep.md and DIR/fig7.png; finished runs are kept in DIR/runs, so rerunning the "
            "same command resumes."
        ),
    )
    p.add_argument("--track", required=True, help="track CSV or bundled name (thruxton)")
    p.add_argument("--value", required=True, type=Path, help="the track's value file (hjspar-solve)")
    p.add_argument(
        "--margins", default=DEFAULT_MARGINS, help=f"comma-separated metres or 'none' ({DEFAULT_MARGINS})"
    )
    p.add_argument("--seeds", type=int, default=5, help="seeds per margin (default 5)")
    p.add_argument("-o", "--output", type=Path, required=True, help="output directory")
    p.add_argument("--max-steps", type=int, default=50_000, help="episode step limit (default 50,000)")
    p.add_argument("--dynamics", choices=["dynamic", "kinematic"], default="dynamic")
    p.add_argument(
        "--creep-speed",
        type=float,
        default=2.0,
        help="below this speed (m/s) the shield's action does not brake; 0: Eq. 7's control only",
    )
    p.add_argument("--workers", type=int, default=1, help="episodes run in parallel processes")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    started, commit = time.time(), git_commit()
    try:
        margins = parse_margins(args.margins)
        if args.seeds < 1:
            raise ValueError(f"--seeds: expected >= 1, got {args.seeds}")
        check_track_value_file(args.value)
        check_writable_dir(args.output)
        config = SweepConfig(
            track=args.track,
            value=str(args.value),
            margins=margins,
            seeds=args.seeds,
            max_steps=args.max_steps,
            dynamics=args.dynamics,
            creep_speed=args.creep_speed,
        )

        def progress(run: SweepRun, row: dict[str, Any]) -> None:
            print(
                f"margin {row['margin']} seed {run.seed}: ECP {row['ECP']:.1f} %, "
                f"AATS {row['AATS']:.1f} km/h, "
                f"{row['interventions_per_km']:.1f} interventions/km "
                f"({row['intervention_events_per_km']:.1f} per event), ended {row['termination']} "
                f"after {row['steps']} steps",
                flush=True,
            )

        rows = run_sweep(config, args.output, workers=args.workers, progress=progress)
        table = summary_table(rows)
        with atomic_write(args.output / "sweep.md", "w") as f:
            f.write(table)
        title = f"SafeRandom on {Path(args.track).stem} ({args.dynamics} car, creep {args.creep_speed:g} m/s)"
        plot_sweep(rows, args.output / "fig7.png", title=title)
        with atomic_write(args.output / "command.txt", "w") as f:
            f.write(provenance("hjspar-sweep", argv, started, commit))
    except USAGE_ERRORS as err:
        return report_error("hjspar-sweep", err)
    print(table)
    print(f"{len(rows)} runs in {args.output} ({time.time() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
