"""``hjspar-collect``: SafeRandom transitions for pretraining, as a sharded dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hjspar._atomic import check_writable_dir
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.data.collect import collect
from hjspar.data.dataset import open_dataset
from hjspar.track_value import check_track_value_file


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hjspar-collect",
        description=(
            "Drive SafeRandom (random actions inside the HJ shield) in training mode and record "
            "every step: SPAR's 42x144 camera crop, speed, action, lx, the HJ value and the true "
            "state. Resumable: rerun with --resume after an interruption."
        ),
    )
    p.add_argument("--track", required=True, help="track CSV or bundled name (thruxton)")
    p.add_argument("--value", required=True, type=Path, help="the track's value file (hjspar-solve)")
    p.add_argument("--margin", type=float, default=4.2, help="shield margin eps, metres (default 4.2)")
    p.add_argument("--steps", type=int, required=True, help="records to collect in all")
    p.add_argument("-o", "--output", type=Path, required=True, help="dataset directory")
    p.add_argument("--resume", action="store_true", help="continue the dataset in OUTPUT")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dynamics", choices=["dynamic", "kinematic"], default="dynamic")
    p.add_argument("--creep-speed", type=float, default=2.0, help="the shield's creep speed, m/s")
    p.add_argument("--shard-size", type=int, default=10_000, help="records per shard")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def progress(done: int, target: int) -> None:
        print(f"\r{done:,} / {target:,} records", end="", file=sys.stderr, flush=True)

    try:
        check_track_value_file(args.value)
        check_writable_dir(args.output)
        report = collect(
            args.output,
            track=args.track,
            value=args.value,
            margin=args.margin,
            steps=args.steps,
            seed=args.seed,
            dynamics=args.dynamics,
            creep_speed=args.creep_speed,
            shard_size=args.shard_size,
            resume=args.resume,
            progress=progress,
        )
    except USAGE_ERRORS as err:
        return report_error("hjspar-collect", err)
    except KeyboardInterrupt:
        print(
            "\nhjspar-collect: interrupted; completed shards are kept: rerun with --resume", file=sys.stderr
        )
        return 130
    dataset = open_dataset(args.output)
    print(
        f"\n{dataset}: {report.new_records:,} new records in {report.seconds:.0f} s "
        f"({report.records_per_second:,.0f} records/s), {report.episodes} episodes finished, "
        f"{dataset.size_on_disk() / 1e9:.2f} GB on disk"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
