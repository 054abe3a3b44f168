"""Learning curves of a run: ``python -m hjspar.training.plots RUNDIR [-o curves.png]``.

Panels, against environment steps: evaluation ECP and AATS (one deterministic lap each, the
paper's Fig. 4), training-episode ECP, and interventions / violations per km over training so far
(the paper's Figs. 8 and 9).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from hjspar._atomic import atomic_write

__all__ = ["plot_run"]


def _read(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def _column(rows: list[dict[str, str]], key: str) -> list[float]:
    return [float(r[key]) if r[key] not in ("", "nan") else float("nan") for r in rows]


def plot_run(rundir: str | Path, output: str | Path | None = None) -> Path:
    """Writes the run's curves (default RUNDIR/curves.png) and returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rundir = Path(rundir)
    evals, episodes = _read(rundir / "eval.csv"), _read(rundir / "episodes.csv")
    if not evals and not episodes:
        raise ValueError(f"{rundir}: no eval.csv or episodes.csv to plot")
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.2))
    if evals:
        steps = _column(evals, "step")
        axes[0].plot(steps, _column(evals, "ECP"), "o-", label="evaluation lap")
        axes[1].plot(steps, _column(evals, "AATS"), "o-")
        axes[3].plot(steps, _column(evals, "train_interventions_per_km"), "o-", label="interventions/km")
        axes[3].plot(steps, _column(evals, "train_violations_per_km"), "s-", label="violations/km")
    if episodes:
        axes[2].plot(_column(episodes, "step"), _column(episodes, "ECP"), ".", alpha=0.5)
    titles = ("ECP (%), eval", "AATS (km/h), eval", "ECP (%), training episodes", "over training so far")
    for ax, title in zip(axes, titles, strict=True):
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[3].set_yscale("symlog", linthresh=1.0)
    axes[3].legend(fontsize=8)
    fig.suptitle(str(rundir), fontsize=9)
    fig.tight_layout()
    path = Path(output) if output is not None else rundir / "curves.png"
    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rundir", type=Path)
    p.add_argument("-o", "--output", type=Path)
    args = p.parse_args(argv)
    print(plot_run(args.rundir, args.output))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
