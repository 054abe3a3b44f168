"""Learning curves: ``python -m hjspar.training.plots RUNDIR [RUNDIR ...] [-o curves.png]``.

Panels, against environment steps: evaluation ECP and AATS (one deterministic lap each, the
paper's Fig. 4), training-episode ECP, and interventions / violations per km over training so far
(the paper's Figs. 8 and 9).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from hjspar._atomic import atomic_write

__all__ = ["plot_run", "plot_runs"]


def _read(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def _column(rows: list[dict[str, str]], key: str) -> list[float]:
    return [float(r[key]) if r[key] not in ("", "nan") else float("nan") for r in rows]


def plot_run(rundir: str | Path, output: str | Path | None = None) -> Path:
    """Writes one run's curves (default RUNDIR/curves.png) and returns the path."""
    rundir = Path(rundir)
    return plot_runs([rundir], output if output is not None else rundir / "curves.png")


def plot_runs(rundirs: list[Path], output: str | Path) -> Path:
    """The curves of several runs overlaid, labelled by directory name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.2))
    for rundir in map(Path, rundirs):
        evals, episodes = _read(rundir / "eval.csv"), _read(rundir / "episodes.csv")
        if not evals and not episodes:
            raise ValueError(f"{rundir}: no eval.csv or episodes.csv to plot")
        name = rundir.name
        if evals:
            steps = _column(evals, "step")
            line = axes[0].plot(steps, _column(evals, "ECP"), "o-", label=name)[0]
            axes[1].plot(steps, _column(evals, "AATS"), "o-", color=line.get_color())
            axes[3].plot(
                steps,
                _column(evals, "train_interventions_per_km"),
                "o-",
                color=line.get_color(),
                label=f"{name}: interventions/km",
            )
            if "train_intervention_events_per_km" in evals[0]:
                axes[3].plot(
                    steps,
                    _column(evals, "train_intervention_events_per_km"),
                    "^:",
                    color=line.get_color(),
                    label=f"{name}: interventions/km (events)",
                )
            axes[3].plot(
                steps,
                _column(evals, "train_violations_per_km"),
                "s--",
                color=line.get_color(),
                label=f"{name}: violations/km",
            )
        if episodes:
            axes[2].plot(_column(episodes, "step"), _column(episodes, "ECP"), ".", alpha=0.5, label=name)
    titles = (
        "ECP (%), evaluation lap",
        "AATS (km/h), evaluation lap",
        "ECP (%), training episodes",
        "per km, over training so far",
    )
    for ax, title in zip(axes, titles, strict=True):
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[3].set_yscale("symlog", linthresh=1.0)
    axes[0].legend(fontsize=7)
    axes[3].legend(fontsize=6)
    fig.tight_layout()
    with atomic_write(output) as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
    return Path(output)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rundirs", type=Path, nargs="+", help="one or more run directories")
    p.add_argument("-o", "--output", type=Path, help="default: RUNDIR/curves.png for one run")
    args = p.parse_args(argv)
    if len(args.rundirs) > 1 and args.output is None:
        p.error("-o is required with several runs")
    print(plot_runs(args.rundirs, args.output or args.rundirs[0] / "curves.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
