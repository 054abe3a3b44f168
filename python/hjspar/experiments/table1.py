"""The paper's main experiment on our simulator: Tables 1 and 4, Figs. 4, 8 and 9.

Every (agent, seed) is one run in ``DIR/runs/<agent>/seed<k>/``:

- learners (SAC, SafeSAC, SPAR and its ablations) train with :class:`hjspar.training.Trainer`
  (their run directory holds its config, logs, checkpoints, ``eval.csv`` and
  ``episodes.csv``); a killed experiment resumes each unfinished run from its checkpoint;
- the agents without learning (Random, SafeRandom, the classical driver) run
  ``BASELINE_EVALUATIONS`` evaluation laps per seed (start line, one lap).

A finished run writes ``result.json`` and is never rerun (a report recomputes its entry from the
run's per-lap files, with the metrics' current definitions). A table entry is, per seed, the
mean of the last three evaluations (learners: every ``eval_interval`` steps; baselines: their
evaluation laps), then mean and std over seeds. Interventions/km (per intervened step and per
intervention event, a maximal run of intervened steps) and violations/km are over the training
episodes (the paper's Figs. 8 and 9) for learners, over the evaluation laps for the baselines, per
kilometre of path driven; runs recorded before events were counted have no events column (n/a).
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import json
import math
import multiprocessing
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hjspar._atomic import atomic_write
from hjspar.metrics import ECP_MAX, interventions_per_km, violations_per_km

__all__ = [
    "AGENTS",
    "RunInterrupted",
    "LEARNERS",
    "METRICS",
    "Job",
    "Table1Config",
    "plot_figures",
    "run_job",
    "run_table1",
    "summarise",
]

# agent key -> (label in the tables, training preset or None for an agent without learning)
AGENTS: dict[str, tuple[str, str | None]] = {
    "random": ("Random", None),
    "saferandom": ("SafeRandom", None),
    "classical": ("Classical (pure pursuit)", None),
    "sac": ("SAC", "sac"),
    "safesac": ("SafeSAC", "safesac"),
    "spar": ("SPAR", "spar"),
    "spar_cold": ("SPAR, no warm start", "spar_cold"),
    "spar_algorithm1": ("SPAR, Algorithm 1's action test", "spar_algorithm1"),
    "spar_critic_warm_start": ("SPAR, critic warm start only (pi_S from scratch)", "spar_critic_warm_start"),
    "spar_deterministic": ("SPAR, deterministic pi_S (Algorithm 1)", "spar_deterministic"),
    "saclag": ("SAC-Lagrangian", "saclag"),
}
LEARNERS = tuple(k for k, (_, p) in AGENTS.items() if p is not None)
DEFAULT_AGENTS = ("random", "saferandom", "classical", "sac", "safesac", "spar")
METRICS = (
    "ECP",
    "ED",
    "AATS",
    "ADE",
    "TrA",
    "TrE",
    "MS",
    "interventions_per_km",
    "intervention_events_per_km",
    "violations_per_km",
    "stuck_share",
)
LAP_METRICS = METRICS[:7]
BASELINE_EVALUATIONS = 3
LAST_EVALUATIONS = 3


@dataclasses.dataclass(frozen=True)
class Table1Config:
    """What the experiment runs.

    Attributes:
        value: the track's HJ value file: SafeRandom's and SafeSAC's shield; logged for the others.
        vae: the pretrained VAE (``hjspar-pretrain vae``) of every learner.
        critic: the pretrained safety critic (``hjspar-pretrain critic``): SPAR's warm start.
        track: bundled name or TUM CSV.
        steps: training steps per learner run (the paper: 250,000).
        seeds: seeds 0..seeds-1 per agent (the paper: 5).
        agents: keys of ``AGENTS``.
        saferandom_margin, safesac_margin: the static shield's eps (our Fig. 7 sweep: 5.5 m).
        spar_margin: eps of every SPAR variant's intervention test on its learned V_S; None keeps
            the presets' 3.0 m (SPAR's release, tuned for L2R's car, not ours).
        dynamics: the simulator's car.
        train_overrides: further ``TrainConfig`` fields for every learner (tests shrink
            warm-up, evaluation interval, episode limits).
        eval_max_steps: step limit of a baseline's evaluation lap.
    """

    value: str
    vae: str | None = None
    critic: str | None = None
    track: str = "thruxton"
    steps: int = 50_000
    seeds: int = 3
    agents: tuple[str, ...] = DEFAULT_AGENTS
    saferandom_margin: float = 5.5
    safesac_margin: float = 5.5
    spar_margin: float | None = None
    dynamics: str = "dynamic"
    train_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    eval_max_steps: int = 50_000

    def __post_init__(self) -> None:
        unknown = [a for a in self.agents if a not in AGENTS]
        if unknown:
            raise ValueError(f"agents: unknown {unknown}; expected some of {', '.join(AGENTS)}")
        if self.spar_margin is not None and not math.isfinite(self.spar_margin):
            raise ValueError(f"spar_margin: expected a finite safety value in metres, got {self.spar_margin}")
        if self.steps < 1 or self.seeds < 1:
            raise ValueError(f"steps and seeds: expected >= 1, got {self.steps} and {self.seeds}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class RunInterrupted(RuntimeError):
    """A training run stopped before its last step (Ctrl-C); its checkpoint resumes it."""


# Set in a process once Ctrl-C reached one of its runs: the runs a process pool has already
# queued on that worker then refuse to start instead of training to the end.
_interrupted = False


@dataclasses.dataclass(frozen=True)
class Job:
    agent: str
    seed: int

    def directory(self, out: Path) -> Path:
        return out / "runs" / self.agent / f"seed{self.seed}"


# --- one run ------------------------------------------------------------------------------------


def run_job(config: dict[str, Any], agent: str, seed: int, out: str) -> dict[str, Any]:
    """Runs (or resumes) one (agent, seed) into its directory; returns its ``result.json``.

    Takes plain data so that worker processes and Ray tasks can call it.
    """
    global _interrupted
    cfg = Table1Config(**config)
    job = Job(agent, seed)
    rundir = job.directory(Path(out))
    done = rundir / "result.json"
    if done.is_file():
        return json.loads(done.read_text())
    if _interrupted:
        raise RunInterrupted(f"{rundir}: not started, the experiment was interrupted")
    rundir.mkdir(parents=True, exist_ok=True)
    try:
        if AGENTS[agent][1] is None:
            result = _run_baseline(cfg, job, rundir)
        else:
            result = _run_learner(cfg, job, rundir)
    except (KeyboardInterrupt, RunInterrupted):
        _interrupted = True
        raise
    with atomic_write(done, "w") as f:
        json.dump(result, f, indent=1)
    return result


def _train_config(cfg: Table1Config, job: Job) -> Any:
    from hjspar.training.config import preset

    fields: dict[str, Any] = {
        "track": cfg.track,
        "value": cfg.value,
        "vae": cfg.vae,
        "critic": cfg.critic,
        "steps": cfg.steps,
        "seed": job.seed,
        "dynamics": cfg.dynamics,
        **cfg.train_overrides,
    }
    if job.agent == "safesac":
        fields["margin"] = cfg.safesac_margin
    preset_name = AGENTS[job.agent][1]
    assert preset_name is not None
    config = preset(preset_name, **fields)
    if config.agent == "spar" and cfg.spar_margin is not None:
        config = dataclasses.replace(config, spar=dataclasses.replace(config.spar, margin=cfg.spar_margin))
    return config


def _run_learner(cfg: Table1Config, job: Job, rundir: Path) -> dict[str, Any]:
    from hjspar.training.checkpoint import has_checkpoint
    from hjspar.training.trainer import Trainer

    resume = has_checkpoint(rundir / "checkpoint")
    trainer = Trainer(_train_config(cfg, job), rundir, resume=resume, progress=False)
    try:
        status = trainer.run()
    finally:
        trainer.close()
    if status != "done":
        raise RunInterrupted(f"{rundir}: training {status} at a checkpoint; rerun to resume")
    return _learner_result(job, rundir)


def _learner_result(job: Job, rundir: Path) -> dict[str, Any]:
    """A learner's entry from its run's eval.csv and episodes.csv."""
    evaluations = _read_csv(rundir / "eval.csv")
    episodes = _read_csv(rundir / "episodes.csv")
    return {
        "agent": job.agent,
        "seed": job.seed,
        "evaluations": len(evaluations),
        **_last_evaluations(evaluations),
        **_per_km(episodes),
    }


def _run_baseline(cfg: Table1Config, job: Job, rundir: Path) -> dict[str, Any]:
    """``BASELINE_EVALUATIONS`` evaluation laps of an agent without learning."""
    from hjspar.agents import PurePursuitDriver, RandomAgent
    from hjspar.experiments.evaluation import blind_env, evaluation_lap
    from hjspar.wrappers import SafetyShield

    rows = []
    for k in range(BASELINE_EVALUATIONS):
        env: Any = blind_env(cfg.track, cfg.dynamics, cfg.eval_max_steps)
        if job.agent == "saferandom":
            env = SafetyShield(env, cfg.value, cfg.saferandom_margin)
        agent: Any = (
            PurePursuitDriver(env.unwrapped.track)
            if job.agent == "classical"
            else RandomAgent(int(np.random.SeedSequence([job.seed, k]).generate_state(1)[0]))
        )
        rows.append(evaluation_lap(env, agent, job.seed))
        env.close()
    with atomic_write(rundir / "eval.json", "w") as f:
        json.dump(rows, f, indent=1)
    return _baseline_result(job, rows)


def _baseline_result(job: Job, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A baseline's entry from its evaluation laps (eval.json)."""
    return {
        "agent": job.agent,
        "seed": job.seed,
        "evaluations": len(rows),
        **{m: float(np.mean([_metric(r, m) for r in rows])) for m in LAP_METRICS},
        **_per_km(rows),
    }


def _recomputed_result(job: Job, rundir: Path) -> dict[str, Any]:
    """A finished run's entry from its per-lap files, so that a report applies the metrics'
    current definitions (ECP capped at 100) to runs recorded before them; ``result.json`` where
    those files are gone."""
    if AGENTS[job.agent][1] is not None and (rundir / "eval.csv").is_file():
        return _learner_result(job, rundir)
    if AGENTS[job.agent][1] is None and (rundir / "eval.json").is_file():
        return _baseline_result(job, json.loads((rundir / "eval.json").read_text()))
    return json.loads((rundir / "result.json").read_text())


def _read_csv(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _metric(row: dict[str, Any], metric: str) -> float:
    """A recorded metric as a number; ECP capped at 100 (runs before the cap recorded 100.008)."""
    value = _number(row[metric])
    return min(value, ECP_MAX) if metric == "ECP" and not math.isnan(value) else value


def _last_evaluations(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    last = rows[-LAST_EVALUATIONS:]
    return {m: float(np.nanmean([_metric(r, m) for r in last])) if last else math.nan for m in LAP_METRICS}


def _per_km(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The safety rates summed over episodes (``hjspar.metrics``' definitions), and the share of
    episodes that ended stuck or not progressing (a learner that stalls, not one that crashes)."""
    distance = sum(_number(r["distance_m"]) for r in rows)
    interventions = sum(_number(r["interventions"]) for r in rows)
    events = [_number(r.get("intervention_events")) for r in rows]  # nan in runs recorded before events
    violations = sum(_number(r["violation"]) for r in rows)
    stuck = sum(r.get("termination") in ("stuck", "not_progressing") for r in rows)
    return {
        "stuck_share": stuck / len(rows) if rows else math.nan,
        "interventions_per_km": interventions_per_km(interventions, distance),
        "intervention_events_per_km": (
            interventions_per_km(sum(events), distance) if np.all(np.isfinite(events)) else math.nan
        ),
        "violations_per_km": violations_per_km(violations, distance),
        "distance_m": distance,
    }


# --- the experiment -----------------------------------------------------------------------------


def run_table1(
    config: Table1Config,
    out: str | os.PathLike[str],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[Job, dict[str, Any]], None] | None = None,
    report_only: bool = False,
) -> list[dict[str, Any]]:
    """Runs every unfinished (agent, seed), then writes the tables and figures into ``out``.

    ``report_only``: run nothing; the tables and figures of the runs finished so far (the tables'
    ``seeds`` column says how many each agent has)."""
    global _interrupted
    _interrupted = False  # a new experiment in this process (the in-process path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_same_config(config, out)
    jobs = [Job(a, s) for a in config.agents for s in range(config.seeds)]
    args = (config.to_dict(), str(out))
    results: dict[Job, dict[str, Any]] = {}

    def finished(job: Job, result: dict[str, Any]) -> None:
        results[job] = result
        if progress is not None:
            progress(job, result)

    if report_only:
        for job in jobs:
            if (job.directory(out) / "result.json").is_file():
                results[job] = _recomputed_result(job, job.directory(out))
        jobs = [j for j in jobs if j in results]
    elif ray_address is not None:
        _run_on_ray(ray_address, jobs, args, finished)
    elif workers <= 1:
        for job in jobs:
            finished(job, run_job(args[0], job.agent, job.seed, args[1]))
    else:
        context = multiprocessing.get_context("spawn")  # no forked OpenMP or torch thread pools
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
            futures = {pool.submit(run_job, args[0], j.agent, j.seed, args[1]): j for j in jobs}
            try:
                for future in concurrent.futures.as_completed(futures):
                    finished(futures[future], future.result())
            except BaseException:
                # Ctrl-C (the running runs checkpoint on their own SIGINT) or a failed run: the
                # pool must not start the queued runs while it winds down
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    ordered = [results[j] for j in jobs]
    rows = summarise(config, ordered)
    _write_tables(rows, out)
    plot_figures(config, out)
    return rows


def _check_same_config(config: Table1Config, out: Path) -> None:
    """A directory holds one experiment: runs are only reused under the same settings (more
    seeds or agents may be added)."""
    path = out / "experiment.json"
    comparable = {k: v for k, v in config.to_dict().items() if k not in ("seeds", "agents")}
    if path.is_file():
        # a setting added to Table1Config after the directory was made reads as its default
        defaults = {f.name: f.default for f in dataclasses.fields(Table1Config)}
        stored = {k: defaults[k] for k in comparable if defaults[k] is not dataclasses.MISSING}
        stored |= json.loads(path.read_text())
        if stored != comparable:
            changed = sorted(k for k in comparable if stored.get(k) != comparable[k])
            raise ValueError(f"{out}: holds an experiment with other settings ({', '.join(changed)})")
    else:
        with atomic_write(path, "w") as f:
            json.dump(comparable, f, indent=1)


def _run_on_ray(
    address: str, jobs: list[Job], args: tuple, finished: Callable[[Job, dict[str, Any]], None]
) -> None:
    """One Ray task per run; ``out`` must be on storage every node sees."""
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("--ray-address needs Ray: pip install 'hjspar[ray]'") from err
    ray.init(address=address, ignore_reinit_error=True)
    task: Any = ray.remote(num_cpus=1)(run_job)
    pending = {task.remote(args[0], j.agent, j.seed, args[1]): j for j in jobs}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            finished(pending.pop(ref), ray.get(ref))


def summarise(config: Table1Config, results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per agent: ``agent`` (its label), ``seeds``, then ``<metric>_mean`` and ``_std``."""
    rows = []
    for agent in config.agents:
        mine = [r for r in results if r["agent"] == agent]
        row: dict[str, Any] = {"agent": AGENTS[agent][0], "key": agent, "seeds": len(mine)}
        for metric in METRICS:
            values = np.array([_number(r[metric]) for r in mine])
            finite = values[np.isfinite(values)]
            row[f"{metric}_mean"] = float(finite.mean()) if finite.size else math.nan
            row[f"{metric}_std"] = float(finite.std()) if finite.size else math.nan
        rows.append(row)
    return rows


TABLE1_COLUMNS = ("agent", *(f"{m}_{s}" for m in METRICS for s in ("mean", "std")), "seeds")


def _write_tables(rows: Sequence[dict[str, Any]], out: Path) -> None:
    with atomic_write(out / "table1.csv", "w") as f:
        writer = csv.DictWriter(f, fieldnames=TABLE1_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)

    def cell(row: dict[str, Any], metric: str, digits: int = 1) -> str:
        mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
        return "n/a" if math.isnan(mean) else f"{mean:.{digits}f} +- {std:.{digits}f}"

    table1 = ["| agent | seeds | ECP (%) | AATS (km/h) |", "|---|---|---|---|"]
    table1 += [f"| {r['agent']} | {r['seeds']} | {cell(r, 'ECP')} | {cell(r, 'AATS')} |" for r in rows]
    table4 = [
        "| agent | ECP (%) | ED (s) | AATS (km/h) | ADE (m) | TrA | TrE | MS "
        "| interventions/km (steps) | interventions/km (events) | violations/km | episodes stuck |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [cell(r, "ECP"), cell(r, "ED"), cell(r, "AATS"), cell(r, "ADE", 2), cell(r, "TrA", 2)]
        cells += [cell(r, "TrE", 2), cell(r, "MS", 1)]
        cells += [cell(r, "interventions_per_km", 2), cell(r, "intervention_events_per_km", 2)]
        cells += [cell(r, "violations_per_km", 2), cell(r, "stuck_share", 2)]
        table4.append(f"| {r['agent']} | " + " | ".join(cells) + " |")
    with atomic_write(out / "tables.md", "w") as f:
        f.write("## Table 1\n\n" + "\n".join(table1) + "\n\n## Table 4\n\n" + "\n".join(table4) + "\n")


# --- figures ------------------------------------------------------------------------------------


def _finished_seeds(out: Path, agent: str, seeds: int) -> list[int]:
    """The seeds below ``seeds`` whose run finished (the figures show those, as the tables do)."""
    return [s for s in range(seeds) if (Job(agent, s).directory(out) / "result.json").is_file()]


def _learner_curves(out: Path, agent: str, seeds: int, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, values (seeds, steps)) of an eval.csv column across the finished seeds."""
    curves = []
    for seed in _finished_seeds(out, agent, seeds):
        rows = _read_csv(Job(agent, seed).directory(out) / "eval.csv")
        if rows:
            curves.append({int(_number(r["step"])): _metric(r, key) for r in rows})
    if not curves:
        return None
    steps = sorted(set.intersection(*(set(c) for c in curves)))
    if not steps:
        return None
    return np.array(steps), np.array([[c[s] for s in steps] for c in curves])


def _window_rates(
    out: Path, agent: str, seeds: int, window: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Training interventions/km and violations/km per ``window`` steps, (seeds, windows) each."""
    per_seed = []
    for seed in _finished_seeds(out, agent, seeds):
        rows = _read_csv(Job(agent, seed).directory(out) / "episodes.csv")
        if rows:
            per_seed.append(rows)
    if not per_seed:
        return None
    last = max(int(_number(r["step"])) for rows in per_seed for r in rows)
    edges = np.arange(0, last + window, window)
    interventions = np.full((len(per_seed), len(edges) - 1), np.nan)
    violations = np.full_like(interventions, np.nan)
    for i, rows in enumerate(per_seed):
        step = np.array([_number(r["step"]) for r in rows])
        bins = np.digitize(step, edges) - 1
        for b in range(len(edges) - 1):
            inside = [r for r, k in zip(rows, bins, strict=True) if k == b]
            rates = _per_km(inside) if inside else None
            if rates is not None and rates["distance_m"] > 0:
                interventions[i, b] = rates["interventions_per_km"]
                violations[i, b] = rates["violations_per_km"]
    return edges[1:], interventions, violations


def _band(ax: Any, x: np.ndarray, values: np.ndarray, agent: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # windows without an episode are NaN
        mean, low, high = np.nanmean(values, 0), np.nanmin(values, 0), np.nanmax(values, 0)
    color = f"C{LEARNERS.index(agent)}"  # one colour per agent in every figure
    ax.plot(x, mean, label=AGENTS[agent][0], color=color)
    ax.fill_between(x, low, high, alpha=0.2, color=color, linewidth=0)


BASELINE_STYLES = {"random": ":", "saferandom": "--", "classical": "-."}  # grey lines, told apart


def plot_figures(config: Table1Config, out: Path, window: int = 5_000) -> None:
    """fig4.png (evaluation ECP and AATS versus steps), fig8.png and fig9.png (training
    interventions/km and violations/km per ``window`` steps); mean over seeds, min-max band;
    agents without learning as dashed lines at their table values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learners = [a for a in config.agents if AGENTS[a][1] is not None]
    baselines = [a for a in config.agents if AGENTS[a][1] is None]
    results = [
        _recomputed_result(Job(agent, seed), Job(agent, seed).directory(out))
        for agent in config.agents
        for seed in _finished_seeds(out, agent, config.seeds)
    ]
    table = {r["key"]: r for r in summarise(config, results)}

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (key, label) in zip(
        axes, (("ECP", "episode completion (%)"), ("AATS", "speed (km/h)")), strict=True
    ):
        for agent in learners:
            curves = _learner_curves(out, agent, config.seeds, key)
            if curves is not None:
                _band(ax, curves[0], curves[1], agent)
        for agent in baselines:
            if agent in table and np.isfinite(table[agent][f"{key}_mean"]):
                ax.axhline(
                    table[agent][f"{key}_mean"],
                    linestyle=BASELINE_STYLES[agent],
                    color="0.35",
                    linewidth=1,
                    label=AGENTS[agent][0],
                )
        ax.set_xlabel("training steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    fig.suptitle("Fig. 4: evaluation every 5,000 steps (1 lap from the start line, deterministic)")
    fig.tight_layout()
    _save(fig, out / "fig4.png")

    for name, index, label in (("fig8.png", 1, "interventions / km"), ("fig9.png", 2, "violations / km")):
        fig, ax = plt.subplots(figsize=(6, 4))
        for agent in learners:
            rates = _window_rates(out, agent, config.seeds, window)
            if rates is not None and (index == 2 or agent != "sac"):  # SAC never intervenes
                _band(ax, rates[0], rates[index], agent)
        ax.set_xlabel("training steps")
        ax.set_ylabel(f"{label} (training, per {window:,} steps)")
        # rates span orders of magnitude between agents (0.01 to 100 per km): linear to 0.1, log above
        ax.set_yscale("symlog", linthresh=0.1)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no learner in this experiment", ha="center", transform=ax.transAxes)
        fig.tight_layout()
        _save(fig, out / name)


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=120)
    plt.close(fig)
