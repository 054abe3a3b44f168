"""``hjspar-experiment table1``: Tables 1 and 4, Figs. 4, 8 and 9 on our simulator."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from hjspar._atomic import atomic_write, check_writable_dir
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.experiments.provenance import git_commit, provenance
from hjspar.experiments.runner import Interrupted
from hjspar.experiments.table1 import (
    AGENTS,
    DEFAULT_AGENTS,
    MARGIN_AGENTS,
    Job,
    Table1Config,
    agent_label,
    publish_runs,
    run_table1,
)
from hjspar.track_value import check_track_value_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", type=Path, required=True, help="experiment directory")
    p.add_argument("--value", type=Path, required=True, help="the track's HJ value file (hjspar-solve)")
    p.add_argument("--vae", type=Path, help="pretrained VAE of the learners (hjspar-pretrain vae)")
    p.add_argument("--critic", type=Path, help="pretrained safety critic, SPAR's warm start")
    p.add_argument(
        "--residual-critic",
        type=Path,
        help="pretrained residual safety critic, spar_residual's warm start "
        "(hjspar-pretrain critic --safety-critic residual)",
    )
    p.add_argument("--track", default="thruxton", help="bundled name or TUM CSV (default thruxton)")
    p.add_argument(
        "--steps", type=int, default=50_000, help="training steps per learner run (paper: 250,000)"
    )
    p.add_argument("--seeds", type=int, default=3, help="seeds per agent (paper: 5)")
    p.add_argument(
        "--agents",
        default=",".join(DEFAULT_AGENTS),
        help=(
            f"comma-separated, of {', '.join(AGENTS)} (default {','.join(DEFAULT_AGENTS)}); "
            f"<agent>@<eps> gives one of {', '.join(MARGIN_AGENTS)} its own margin (spar@4.5)"
        ),
    )
    p.add_argument("--margin", type=float, default=5.5, help="SafeRandom's and SafeSAC's shield eps (m)")
    p.add_argument(
        "--spar-margin",
        type=float,
        help="eps of SPAR's test on its learned safety value (m; default: the release's 3.0)",
    )
    p.add_argument(
        "--eval-max-steps",
        type=int,
        default=50_000,
        help="step limit of an evaluation lap (default 50,000, the paper's episode limit)",
    )
    p.add_argument(
        "--last-evaluations",
        type=int,
        default=3,
        help="a learner's entry per seed: the mean of its last N evaluations (default 3; paper scale: 5)",
    )
    p.add_argument("--workers", type=int, default=1, help="runs in parallel processes")
    p.add_argument("--ray-address", help="run each (agent, seed) as a Ray task on this cluster")
    p.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: write the tables and figures of the runs finished so far",
    )
    p.add_argument(
        "--runs-from",
        type=Path,
        help="with --report-only: first copy the finished runs of this experiment directory into "
        "-o (a results folder: no checkpoints, event files or locks; inputs named by file name)",
    )


def run(args: argparse.Namespace) -> int:
    started, commit = time.time(), git_commit()
    try:
        config = Table1Config(
            value=str(args.value),
            vae=None if args.vae is None else str(args.vae),
            critic=None if args.critic is None else str(args.critic),
            residual_critic=None if args.residual_critic is None else str(args.residual_critic),
            track=args.track,
            steps=args.steps,
            seeds=args.seeds,
            agents=tuple(a.strip() for a in args.agents.split(",") if a.strip()),
            saferandom_margin=args.margin,
            safesac_margin=args.margin,
            spar_margin=args.spar_margin,
            eval_max_steps=args.eval_max_steps,
            last_evaluations=args.last_evaluations,
            train_overrides={"eval_max_steps": args.eval_max_steps},
        )
        for name in (
            "value",
            "vae",
            "critic",
            "residual_critic",
        ):  # a report reads only the runs: it needs none of them
            path = getattr(args, name)
            if path is not None and not args.report_only and not path.is_file():
                raise ValueError(f"--{name.replace('_', '-')}: no such file: {path}")
        if args.runs_from is not None and not args.report_only:
            raise ValueError("--runs-from: only with --report-only (it publishes finished runs)")
        if not args.report_only:
            check_track_value_file(args.value)
        check_writable_dir(args.output)
        if args.runs_from is not None:
            published = publish_runs(config, args.runs_from, args.output)
            print(f"published {len(published)} finished runs from {args.runs_from}", flush=True)

        def progress(job: Job, result: dict[str, Any]) -> None:
            print(
                f"{agent_label(job.agent)} seed {job.seed}: ECP {result['ECP']:.1f} %, "
                f"AATS {result['AATS']:.1f} km/h, {result['violations_per_km']:.2f} violations/km",
                flush=True,
            )

        run_table1(
            config,
            args.output,
            workers=args.workers,
            ray_address=args.ray_address,
            progress=progress,
            report_only=args.report_only,
        )
    except USAGE_ERRORS as err:
        return report_error("hjspar-experiment table1", err)
    except (KeyboardInterrupt, Interrupted):
        print("\nhjspar-experiment table1: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    # the training command's provenance stays; a report of finished runs gets its own
    with atomic_write(args.output / ("report.txt" if args.report_only else "command.txt"), "w") as f:
        f.write(provenance("hjspar-experiment", args.argv, started, commit))
    print((args.output / "tables.md").read_text())
    return 0
