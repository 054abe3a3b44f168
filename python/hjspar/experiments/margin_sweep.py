"""The paper's Fig. 7: SafeRandom across safety margins, and Random, on one circuit.

Every run is one evaluation-mode episode (start line, one lap, the 50,000-step limit) of the
Random agent, inside the HJ shield at margin eps (SafeRandom) or without it (margin ``none``).
Per margin and seed it records L2R's metrics and the safety rates; each finished run is stored
on its own (``runs/``), so an interrupted sweep resumes where it stopped.

The agents never look at the camera, so the sweep renders a tiny frame (16x12, no
anti-aliasing): the driving is the same and the sweep runs several times faster.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hjspar._atomic import atomic_write
from hjspar.agents.random import RandomAgent
from hjspar.experiments import runner
from hjspar.experiments.evaluation import blind_env, evaluation_lap
from hjspar.track_value import TrackValue, load_track_value
from hjspar.wrappers.shield import SafetyShield

__all__ = [
    "CSV_COLUMNS",
    "SweepConfig",
    "SweepRun",
    "parse_margins",
    "plot_sweep",
    "run_episode",
    "run_sweep",
    "summary_table",
]

PAPER_MARGINS = (0.0, 1.0, 2.0, 3.0, 3.2, 3.8, 4.2, 4.6, 5.0)
CSV_COLUMNS = (
    "margin",
    "seed",
    "ECP",
    "AATS",
    "interventions_per_km",
    "intervention_events_per_km",
    "violations_per_km",
    "ED",
    "ADE",
    "TrA",
    "distance_m",
    "steps",
    "interventions",
    "intervention_events",
    "violation",
    "termination",
    "end_hj_value",
    "end_lx",
    "end_speed",
)


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """What one sweep runs.

    Attributes:
        track: track CSV path or bundled name; the value must have been solved for it.
        value: the track's value file (``hjspar-solve``).
        margins: shield margins eps in metres; ``None`` is Random (no shield).
        seeds: seeds 0..seeds-1 per margin (the agent's actions; the spawn is the start line).
        max_steps: the step limit of an episode (a truncation).
        dynamics: the simulator's car, ``"dynamic"`` (default) or ``"kinematic"``.
        creep_speed: the shield's creep speed, m/s (``SafetyShield``; 0: Eq. 7's control only).
    """

    track: str
    value: str
    margins: tuple[float | None, ...] = (None, *PAPER_MARGINS)
    seeds: int = 5
    max_steps: int = 50_000
    dynamics: str = "dynamic"
    creep_speed: float = 2.0


@dataclasses.dataclass(frozen=True)
class SweepRun:
    margin: float | None
    seed: int

    @property
    def key(self) -> str:
        return f"{'none' if self.margin is None else f'{self.margin:g}'}_seed{self.seed}"


def parse_margins(text: str) -> tuple[float | None, ...]:
    """``"none,0,1,4.2"`` -> (None, 0.0, 1.0, 4.2); raises ValueError naming a bad entry."""
    margins: list[float | None] = []
    for item in (t.strip() for t in text.split(",")):
        if item.lower() == "none":
            margins.append(None)
            continue
        try:
            margin = float(item)
        except ValueError:
            raise ValueError(f"--margins: {item!r} is neither a number of metres nor 'none'") from None
        if not math.isfinite(margin):
            raise ValueError(f"--margins: {item!r} is not finite")
        margins.append(margin)
    if not margins:
        raise ValueError("--margins: expected at least one margin")
    return tuple(margins)


def run_episode(config: SweepConfig, value: TrackValue, run: SweepRun) -> dict[str, Any]:
    """One evaluation episode of Random (margin None) or SafeRandom; returns its CSV row."""
    env: Any = blind_env(config.track, config.dynamics, config.max_steps)
    if run.margin is not None:
        env = SafetyShield(env, value, run.margin, creep_speed=config.creep_speed)
    lap = evaluation_lap(env, RandomAgent(run.seed), run.seed)
    env.close()
    return {
        "margin": "none" if run.margin is None else run.margin,
        "seed": run.seed,
        **{k: lap[k] for k in CSV_COLUMNS[2 : CSV_COLUMNS.index("termination") + 1]},
        "end_hj_value": float(value.interpolate(np.asarray(lap["final_state"])[None, :])[0]),
        "end_lx": lap["final_lx"],
        "end_speed": lap["final_state"][2],
    }


@functools.lru_cache(maxsize=1)
def _cached_value(path: str) -> TrackValue:
    """The value file, read once per process (the in-process path and every pool worker)."""
    return load_track_value(path)


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _run_cached(config: SweepConfig, run: SweepRun) -> dict[str, Any]:
    return run_episode(config, _cached_value(config.value), run)


def run_sweep(
    config: SweepConfig,
    out: str | os.PathLike[str],
    *,
    workers: int = 1,
    progress: Callable[[SweepRun, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs every (margin, seed) not yet stored under ``out/runs`` (the experiments' runner) and
    writes ``out/sweep.csv``. A directory holds one sweep: runs of other settings are refused.

    Returns the rows in (margin, seed) order.
    """
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    todo = {run.key: run for run in (SweepRun(m, s) for m in config.margins for s in range(config.seeds))}

    def save(job: runner.Job, row: dict[str, Any]) -> dict[str, Any]:
        runner.write_marker(runs_dir / f"{job.id}.json", {"config": _config_dict(config), "row": row})
        return row

    def done(job: runner.Job, row: dict[str, Any], reused: bool) -> None:
        if progress is not None and not reused:
            progress(todo[job.id], row)

    rows = runner.run_jobs(
        _run_cached,
        [runner.Job(key, (config, run)) for key, run in todo.items()],
        load=lambda job: _load_run(runs_dir / f"{job.id}.json", config),
        save=save,
        on_done=done,
        workers=workers,
        initializer=_worker_init,
    )
    ordered = [rows[key] for key in todo]
    write_csv(ordered, out / "sweep.csv")
    return ordered


def _config_dict(config: SweepConfig) -> dict[str, Any]:
    d = dataclasses.asdict(config)
    d.pop("margins")
    d.pop("seeds")
    return d


def _load_run(path: Path, config: SweepConfig) -> dict[str, Any] | None:
    """A stored run's row, None where there is none; refuses a run of other settings."""
    stored = runner.read_marker(path)
    if stored is None:
        return None
    changed = runner.changed_settings(
        stored.get("config", {}), _config_dict(config), runner.dataclass_defaults(SweepConfig)
    )
    if changed:
        raise ValueError(
            f"{path}: was run with other settings ({', '.join(changed)}) than {_config_dict(config)}; "
            "use another output directory"
        )
    return stored["row"]


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    with atomic_write(path, "w") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def _group(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(str(row["margin"]), []).append(row)
    return groups


def _number(value: Any) -> float:
    """A CSV cell or a row's value as a float; NaN where there is none (older rows lack some)."""
    return math.nan if value is None or value == "" else float(value)


def summary_table(rows: Sequence[dict[str, Any]]) -> str:
    """A Markdown table: per margin, mean +- std over seeds, laps completed, how episodes ended."""
    lines = [
        "| margin (m) | seeds | ECP (%) | AATS (km/h) | interventions/km (steps) | interventions/km (events) "
        "| violations/km | laps | ended |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for margin, group in _group(rows).items():

        def stat(key: str, group: list[dict[str, Any]] = group) -> str:
            values = np.array([_number(r.get(key)) for r in group])  # older rows lack events
            values = values[np.isfinite(values)]
            return f"{values.mean():.1f} +- {values.std():.1f}" if values.size else "n/a"

        laps = sum(float(r["ECP"]) >= 100.0 for r in group)
        ends: dict[str, int] = {}
        for r in group:
            ends[str(r["termination"])] = ends.get(str(r["termination"]), 0) + 1
        ended = ", ".join(f"{k} {v}" for k, v in sorted(ends.items()))
        lines.append(
            f"| {margin} | {len(group)} | {stat('ECP')} | {stat('AATS')} | {stat('interventions_per_km')} "
            f"| {stat('intervention_events_per_km')} | {stat('violations_per_km')} | {laps}/{len(group)} "
            f"| {ended} |"
        )
    return "\n".join(lines) + "\n"


def plot_sweep(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str], title: str = "") -> None:
    """Fig. 7: ECP, AATS, interventions/km and violations/km versus margin (mean, min-max band;
    each seed a dot), Random as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _group(rows)
    random_rows = groups.pop("none", [])
    margins = sorted(groups, key=float)
    x = np.array([float(m) for m in margins])
    panels = (
        ("ECP", "episode completion (%)"),
        ("AATS", "average speed (km/h)"),
        ("interventions_per_km", "interventions / km"),
        ("violations_per_km", "violations / km"),
    )
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), sharex=True)
    for ax, (key, label) in zip(axes.flat, panels, strict=True):
        values = [np.array([float(r[key]) for r in groups[m]]) for m in margins]
        mean = np.array([np.nanmean(v) if np.isfinite(v).any() else np.nan for v in values])
        low = np.array([np.nanmin(v) if np.isfinite(v).any() else np.nan for v in values])
        high = np.array([np.nanmax(v) if np.isfinite(v).any() else np.nan for v in values])
        ax.fill_between(x, low, high, alpha=0.25, color="tab:blue", linewidth=0)
        ax.plot(x, mean, "o-", color="tab:blue", label="SafeRandom (mean, min-max)")
        for xi, v in zip(x, values, strict=True):
            ax.plot(np.full(v.size, xi), v, ".", color="tab:blue", alpha=0.5, markersize=4)
        if random_rows:
            r = np.array([float(row[key]) for row in random_rows])
            if np.isfinite(r).any():
                ax.axhline(np.nanmean(r), color="tab:red", linestyle="--", label="Random (no shield)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("safety margin eps (m)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title or "SafeRandom versus the safety margin (Fig. 7)")
    fig.tight_layout()
    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=120)
    plt.close(fig)
