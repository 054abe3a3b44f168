"""Tables and figures of the Appendix A study (Figs. 5 and 6). Imports matplotlib (Agg) lazily,
so only the CLI that draws them pays for it."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import hjspar
from hjspar._atomic import atomic_write
from hjspar.experiments.appendix_a import SYSTEMS, RunResult, SystemName

# The targets for tau = 1 (both double-Q settings): (uniform, band) accuracy.
TARGETS: dict[str, tuple[float, float]] = {
    "double_integrator": (0.97, 0.85),
    "dubins": (0.95, 0.80),
}


@dataclasses.dataclass(frozen=True)
class SummaryRow:
    """Final (and early) accuracies of one configuration over its seeds."""

    system: SystemName
    tau: float
    double_q: bool
    seeds: int
    updates: int
    uniform_mean: float
    uniform_std: float
    band_mean: float
    band_std: float
    early_update: int
    early_uniform_mean: float
    early_band_mean: float

    @property
    def method(self) -> str:
        return "clipped double-Q" if self.double_q else "vanilla"


def _groups(results: Sequence[RunResult]) -> dict[tuple[str, float, bool], list[RunResult]]:
    groups: dict[tuple[str, float, bool], list[RunResult]] = {}
    for r in results:
        groups.setdefault((r.config.system, r.config.tau, r.config.double_q), []).append(r)
    return groups


def _early_index(result: RunResult) -> int:
    """The evaluation nearest a fifth of training: the 'early' of the paper's double-Q claim."""
    wanted = result.updates[-1] / 5
    return int(np.argmin([abs(u - wanted) for u in result.updates]))


def summarize(results: Sequence[RunResult]) -> list[SummaryRow]:
    """One row per (system, tau, double-Q): mean and (population) std over seeds."""
    rows = []
    for (system, tau, double_q), runs in _groups(results).items():
        uniform = np.array([r.uniform_accuracy[-1] for r in runs])
        band = np.array([r.band_accuracy[-1] for r in runs])
        early = _early_index(runs[0])
        rows.append(
            SummaryRow(
                system=system,  # type: ignore[arg-type]
                tau=tau,
                double_q=double_q,
                seeds=len(runs),
                updates=runs[0].updates[-1],
                uniform_mean=float(uniform.mean()),
                uniform_std=float(uniform.std()),
                band_mean=float(band.mean()),
                band_std=float(band.std()),
                early_update=runs[0].updates[early],
                early_uniform_mean=float(np.mean([r.uniform_accuracy[early] for r in runs])),
                early_band_mean=float(np.mean([r.band_accuracy[early] for r in runs])),
            )
        )
    return rows


def write_table_csv(rows: Sequence[SummaryRow], path: Path) -> None:
    fields = [f.name for f in dataclasses.fields(SummaryRow)]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _fmt(v) for k, v in dataclasses.asdict(row).items()})
    with atomic_write(path, "w") as f:
        f.write(buffer.getvalue())


def _fmt(value: Any) -> Any:
    return f"{value:.4f}" if isinstance(value, float) and not value.is_integer() else value


def table_markdown(rows: Sequence[SummaryRow]) -> str:
    """The final accuracies (%) as a Markdown table, with the early ones and the issue's targets."""
    lines = [
        "| system | tau | method | seeds | uniform (%) | band (%) | early: update"
        " | early uniform (%) | early band (%) | target uniform / band (%) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        target = TARGETS.get(r.system)
        target_text = f"{target[0] * 100:.0f} / {target[1] * 100:.0f}" if target and r.tau == 1 else ""
        lines.append(
            f"| {r.system} | {r.tau:g} | {r.method} | {r.seeds} "
            f"| {r.uniform_mean * 100:.1f} +- {r.uniform_std * 100:.1f} "
            f"| {r.band_mean * 100:.1f} +- {r.band_std * 100:.1f} "
            f"| {r.early_update} | {r.early_uniform_mean * 100:.1f} "
            f"| {r.early_band_mean * 100:.1f} "
            f"| {target_text} |"
        )
    return "\n".join(lines) + "\n"


def write_table_md(rows: Sequence[SummaryRow], path: Path) -> None:
    with atomic_write(path, "w") as f:
        f.write(table_markdown(rows))


def write_curves_csv(results: Sequence[RunResult], path: Path) -> None:
    """Every evaluation point of every run, one row each."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        [
            "system",
            "tau",
            "double_q",
            "seed",
            "update",
            "gamma",
            "uniform_accuracy",
            "band_accuracy",
            "td_loss",
        ]
    )
    for r in results:
        c = r.config
        for row in zip(r.updates, r.gammas, r.uniform_accuracy, r.band_accuracy, r.losses, strict=True):
            update, gamma, uniform, band, loss = row
            writer.writerow(
                [
                    c.system,
                    f"{c.tau:g}",
                    int(c.double_q),
                    c.seed,
                    update,
                    f"{gamma:.6f}",
                    f"{uniform:.4f}",
                    f"{band:.4f}",
                    "" if math.isnan(loss) else f"{loss:.6g}",
                ]
            )
    with atomic_write(path, "w") as f:
        f.write(buffer.getvalue())


# --- figures -----------------------------------------------------------------------------------


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=130, bbox_inches="tight")


def plot_fig5_double_integrator(value: hjspar.Value, path: Path) -> None:
    """Fig. 5a: the ground-truth value over (x, v) with its zero contour in black."""
    plt = _pyplot()
    x, v = value.grid.coordinate_vectors
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    mesh = ax.pcolormesh(x, v, value.final.T, cmap="RdBu", shading="auto", vmin=-1.0, vmax=1.0)
    ax.contour(x, v, value.final.T, levels=[0.0], colors="black", linewidths=1.5)
    fig.colorbar(mesh, ax=ax, label="$V_S(x, v)$")
    ax.set(xlabel="position x", ylabel="velocity v", title="Double integrator: ground-truth $V_S$")
    _save(fig, path)
    plt.close(fig)


def plot_fig5_dubins(
    value: hjspar.Value, path: Path, headings: Sequence[float] = (0.0, 0.5, 1.0, -0.5)
) -> None:
    """Fig. 5b as slices: the value over (x, y) at a few headings (in units of pi) with its zero
    contour (the slices of the zero isosurface) and the unit disk (the failure set) dashed."""
    plt = _pyplot()
    x, y, theta = value.grid.coordinate_vectors
    fig, axes = plt.subplots(1, len(headings), figsize=(3.4 * len(headings), 3.4), sharey=True)
    circle = np.linspace(0.0, 2.0 * math.pi, 200)
    for ax, heading in zip(np.atleast_1d(axes), headings, strict=True):
        k = int(np.argmin(np.abs(np.angle(np.exp(1j * (theta - heading * math.pi))))))
        plane = value.final[:, :, k]
        mesh = ax.pcolormesh(x, y, plane.T, cmap="RdBu", shading="auto", vmin=-1.0, vmax=1.0)
        ax.contour(x, y, plane.T, levels=[0.0], colors="black", linewidths=1.5)
        ax.plot(np.cos(circle), np.sin(circle), "k--", linewidth=0.8)
        ax.annotate(
            "",
            xy=(2.4 + 0.4 * math.cos(theta[k]), -2.4 + 0.4 * math.sin(theta[k])),
            xytext=(2.4, -2.4),
            arrowprops={"arrowstyle": "->"},
        )
        ax.set(title=f"heading {theta[k] / math.pi:+.2f}$\\pi$", xlabel="x", aspect="equal")
    np.atleast_1d(axes)[0].set_ylabel("y")
    fig.colorbar(mesh, ax=axes, label="$V_S(x, y, \\theta)$", shrink=0.85)
    fig.suptitle("Dubins car: ground-truth $V_S$, zero level set in black (unit disk dashed)")
    _save(fig, path)
    plt.close(fig)


def plot_fig6(results: Sequence[RunResult], path: Path) -> None:
    """Fig. 6: accuracy versus updates, mean over seeds with the min-max spread shaded; one row per
    system, columns uniform and band; colour = tau, dashed = clipped double-Q."""
    plt = _pyplot()
    groups = _groups(results)
    systems = [s for s in SYSTEMS if any(k[0] == s for k in groups)]
    taus = sorted({k[1] for k in groups}, reverse=True)
    colours = dict(zip(taus, plt.get_cmap("viridis")(np.linspace(0.0, 0.85, len(taus))), strict=True))
    fig, axes = plt.subplots(len(systems), 2, figsize=(11, 3.6 * len(systems)), squeeze=False)
    for row, system in enumerate(systems):
        for col, (field, name) in enumerate(
            [("uniform_accuracy", "uniform states"), ("band_accuracy", "band |V| < 0.1")]
        ):
            ax = axes[row, col]
            for (s, tau, double_q), runs in sorted(groups.items(), key=lambda kv: (-kv[0][1], kv[0][2])):
                if s != system:
                    continue
                updates = np.asarray(runs[0].updates)
                acc = 100.0 * np.array([getattr(r, field) for r in runs])
                style = "--" if double_q else "-"
                label = runs[0].config.label
                ax.plot(updates, acc.mean(axis=0), style, color=colours[tau], label=label)
                ax.fill_between(updates, acc.min(axis=0), acc.max(axis=0), color=colours[tau], alpha=0.12)
            target = TARGETS.get(system)
            if target:
                ax.axhline(100 * target[col], color="grey", linewidth=0.8, linestyle=":")
            ax.set(
                xlabel="updates",
                ylabel="accuracy (%)",
                title=f"{system}: {name}",
                ylim=(50 if col == 0 else 40, 100),
            )
            ax.grid(alpha=0.3)
    axes[0, 1].legend(fontsize=8, loc="lower right")
    fig.suptitle("Safe / unsafe classification accuracy of the learned value (dotted: the issue's target)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
