"""``hjspar-experiment``: the paper's experiments, one subcommand each.

To add an experiment, write its ``add_arguments(parser)`` and ``run(args) -> int`` and add a
:class:`Subcommand` to :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from hjspar._atomic import atomic_write, check_writable_dir
from hjspar.cli import experiment_safety_policy, experiment_table1
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.experiments.provenance import git_commit, provenance


@dataclasses.dataclass(frozen=True)
class Subcommand:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _comma_list(kind: Callable[[str], object]) -> Callable[[str], list]:
    def parse(text: str) -> list:
        try:
            return [kind(item) for item in text.split(",") if item.strip()]
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list: {err}") from err

    return parse


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


# --- appendix-a --------------------------------------------------------------------------------


def _appendix_a_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path("results/appendix_a"),
        help="output folder (default: results/appendix_a)",
    )
    parser.add_argument(
        "--ground-truth",
        type=Path,
        default=None,
        help="folder caching the ground-truth values (default: OUTPUT/ground_truth)",
    )
    parser.add_argument("--seeds", type=_positive_int, default=5, help="seeds 0..N-1 (default 5)")
    parser.add_argument(
        "--updates",
        type=_positive_int,
        default=10_000,
        help="gradient updates per run (default 10000)",
    )
    parser.add_argument(
        "--workers",
        type=_positive_int,
        default=2,
        help="processes training runs in parallel (default 2)",
    )
    parser.add_argument(
        "--systems",
        type=_comma_list(str),
        default=["double_integrator", "dubins"],
        help="comma-separated: double_integrator,dubins",
    )
    parser.add_argument(
        "--taus",
        type=_comma_list(float),
        default=[1.0, 0.1, 0.01],
        help="target-network rates (default 1,0.1,0.01)",
    )
    parser.add_argument(
        "--methods",
        type=_comma_list(str),
        default=["vanilla", "clipped"],
        help="comma-separated: vanilla (DQN), clipped (clipped double-Q); default both",
    )
    parser.add_argument(
        "--gamma-max",
        type=float,
        default=None,
        help="the discount schedule's cap (default: RunConfig's)",
    )
    parser.add_argument(
        "--average-rate",
        type=float,
        default=None,
        help="rate of the evaluated Polyak average of the weights, 0: the online network "
        "(default: RunConfig's)",
    )
    parser.add_argument(
        "--head",
        choices=("auto", "plain", "bounded"),
        default="auto",
        help="Q head: bounded, l(x) - softplus(MLP(x)) <= l(x); plain, MLP(x); auto (default): "
        "each system's (bounded for the Dubins car, plain for the double integrator)",
    )


def _run_appendix_a(args: argparse.Namespace) -> int:
    from hjspar.experiments import appendix_a as study
    from hjspar.experiments import appendix_a_report as report

    started, commit = time.time(), git_commit()
    unknown = [s for s in args.systems if s not in study.SYSTEMS]
    if unknown or not args.systems:
        raise ValueError(f"--systems: unknown {unknown}; choose from {','.join(study.SYSTEMS)}")
    bad_tau = [t for t in args.taus if not 0 < t <= 1]
    if bad_tau or not args.taus:
        raise ValueError(f"--taus: each must lie in (0, 1], got {args.taus}")
    methods = {"vanilla": False, "clipped": True}
    if not args.methods or any(m not in methods for m in args.methods):
        raise ValueError(f"--methods: expected vanilla and/or clipped, got {args.methods}")
    if args.gamma_max is not None and not 0.9 <= args.gamma_max < 1:
        raise ValueError(f"--gamma-max: must lie in [0.9, 1), got {args.gamma_max}")
    if args.average_rate is not None and not 0 <= args.average_rate <= 1:
        raise ValueError(f"--average-rate: must lie in [0, 1], got {args.average_rate}")
    out: Path = args.output
    check_writable_dir(out)
    out.mkdir(parents=True, exist_ok=True)

    evaluation, ground_truth = {}, {}
    for name in args.systems:
        system = study.SYSTEMS[name]
        t0 = time.time()
        value = study.load_or_solve_ground_truth(system, args.ground_truth or out / "ground_truth")
        ground_truth[name] = value
        evaluation[name] = study.make_evaluation_sets(system, value)
        print(
            f"[appendix-a] ground truth {name} on {value.grid.shape}: {value.info.stop_reason} "
            f"at t = {value.info.final_time:.2f} s ({time.time() - t0:.1f} s)",
            flush=True,
        )

    configs = study.study_configs(
        args.systems,
        args.taus,
        range(args.seeds),
        args.updates,
        double_q=[methods[m] for m in args.methods],
        **{
            field: getattr(args, field)
            for field in ("gamma_max", "average_rate")
            if getattr(args, field) is not None
        },
        **({} if args.head == "auto" else {"bounded_by_margin": args.head == "bounded"}),
    )
    count = [0]

    def progress(result: study.RunResult, reused: bool) -> None:
        count[0] += 1
        print(
            f"[appendix-a] {count[0]}/{len(configs)} {result.config.run_id}: "
            f"uniform {100 * result.uniform_accuracy[-1]:.1f}%, "
            f"band {100 * result.band_accuracy[-1]:.1f}%"
            f" ({'stored' if reused else f'{result.wall_s:.0f} s'})",
            flush=True,
        )

    results = study.run_study(configs, evaluation, out / "runs", args.workers, progress)

    rows = report.summarize(results)
    report.write_table_csv(rows, out / "table.csv")
    report.write_table_md(rows, out / "table.md")
    report.write_curves_csv(results, out / "curves.csv")
    for name, value in ground_truth.items():
        plot = report.plot_fig5_double_integrator if name == "double_integrator" else report.plot_fig5_dubins
        plot(value, out / f"fig5_{name}.png")
    report.plot_fig6(results, out / "fig6.png")
    extra = {
        "runs": f"{len(results)} ({sum(r.wall_s for r in results):.0f} s of training in all)",
        "ground_truth": ", ".join(
            f"{n} {v.grid.shape} {v.info.stop_reason} at t={v.info.final_time:.2f} s"
            for n, v in ground_truth.items()
        ),
    }
    with atomic_write(out / "command.txt", "w") as f:
        f.write(provenance("hjspar-experiment", args.argv, started, commit, extra))
    print(report.table_markdown(rows), end="")
    print(f"[appendix-a] wrote {out} in {time.time() - started:.0f} s", flush=True)
    return 0


SUBCOMMANDS: tuple[Subcommand, ...] = (
    Subcommand(
        "appendix-a",
        "Appendix A: convergence of the learned safety value (Figs. 5, 6)",
        _appendix_a_arguments,
        _run_appendix_a,
    ),
    Subcommand(
        "table1",
        "Tables 1 and 4, Figs. 4, 8, 9: Random, SafeRandom, SAC, SafeSAC, SPAR, the classical driver",
        experiment_table1.add_arguments,
        experiment_table1.run,
    ),
    Subcommand(
        "safety-policy",
        "what a SPAR run's safety policy does: its spread and what it maximises, from a checkpoint",
        experiment_safety_policy.add_arguments,
        experiment_safety_policy.run,
    ),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hjspar-experiment", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    for cmd in SUBCOMMANDS:
        sub = subparsers.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(sub)
        sub.set_defaults(handler=cmd.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        return args.handler(args)
    except USAGE_ERRORS as err:
        return report_error(f"hjspar-experiment {argv[0]}", err)


if __name__ == "__main__":
    sys.exit(main())
