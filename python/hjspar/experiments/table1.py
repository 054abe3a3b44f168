"""The paper's main experiment on our simulator: Tables 1 and 4, Figs. 4, 8 and 9.

Every (agent, seed) is one run in ``DIR/runs/<agent>/seed<k>/``:

- learners (SAC, SafeSAC, SPAR and its ablations) train with :class:`hjspar.training.Trainer`
  (their run directory holds its config, logs, checkpoints, ``eval.csv`` and
  ``episodes.csv``); a killed experiment resumes each unfinished run from its checkpoint;
- the agents without learning (Random, SafeRandom, the classical driver) run
  ``BASELINE_EVALUATIONS`` evaluation laps per seed (start line, one lap).

The runs go through the experiments' runner (``runner``: resume, a process pool or Ray, one Ctrl-C
policy). A finished run writes ``result.json`` and is never rerun (a report recomputes its entry
from the run's per-lap files, with the metrics' current definitions); the tables and figures are
``table1_report``'s. ``publish_runs`` copies the finished runs into a results folder. A table entry
is, per seed, the mean of the last three evaluations (learners: every ``eval_interval`` steps;
baselines: their evaluation laps), then mean and std over seeds. Interventions/km (per intervened
step and per intervention event, a maximal run of intervened steps) and violations/km are over the
training episodes (the paper's Figs. 8 and 9) for learners, over the evaluation laps for the
baselines, per kilometre of path driven; runs recorded before events were counted have no events
column (n/a).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hjspar._atomic import atomic_write
from hjspar.experiments import runner
from hjspar.experiments.runner import Interrupted
from hjspar.metrics import ECP_MAX, interventions_per_km, violations_per_km

__all__ = [
    "AGENTS",
    "MARGIN_AGENTS",
    "agent_kind",
    "agent_label",
    "agent_margin",
    "agent_preset",
    "RunInterrupted",
    "LEARNERS",
    "METRICS",
    "Job",
    "Table1Config",
    "run_job",
    "run_table1",
    "publish_runs",
    "violations_per_km_after",
]

# agent key -> (label in the tables, training preset or None for an agent without learning)
AGENTS: dict[str, tuple[str, str | None]] = {
    "random": ("Random", None),
    "saferandom": ("SafeRandom", None),
    "classical": ("Classical (pure pursuit)", None),
    "sac": ("SAC", "sac"),
    "safesac": ("SafeSAC", "safesac"),
    "safesac_stored": ("SafeSAC storing its shield's transitions", "safesac_stored"),
    "spar": ("SPAR", "spar"),
    "spar_cold": ("SPAR, no warm start", "spar_cold"),
    "spar_algorithm1": ("SPAR, Algorithm 1's action test", "spar_algorithm1"),
    "spar_critic_warm_start": ("SPAR, critic warm start only (pi_S from scratch)", "spar_critic_warm_start"),
    "spar_deterministic": ("SPAR, deterministic pi_S (Algorithm 1)", "spar_deterministic"),
    "spar_hj_fallback": ("SPAR, HJ fallback", "spar_hj_fallback"),
    "spar_hj_shield": ("SPAR inside the HJ shield", "spar_hj_shield"),
    "spar_hj_handover": ("SPAR, HJ shield until step 25k", "spar_hj_handover"),
    "spar_hj_rescues": ("SPAR, pi_S trained on the HJ rescues until step 25k", "spar_hj_rescues"),
    "spar_low_entropy": ("SPAR, pi_S entropy weight 0.01", "spar_low_entropy"),
    "spar_hj_rescues_low_entropy": (
        "SPAR, pi_S trained on the HJ rescues until step 25k, entropy weight 0.01",
        "spar_hj_rescues_low_entropy",
    ),
    "spar_critic_argmax": ("SPAR, safety action argmax_u Q_S on a 9x9 grid", "spar_critic_argmax"),
    "spar_hj_rescues_critic_argmax": (
        "SPAR, pi_S trained on the HJ rescues until step 25k, safety action argmax_u Q_S",
        "spar_hj_rescues_critic_argmax",
    ),
    "spar_max_target": ("SPAR, argmax_u Q_S actions and Eq. 6's max target", "spar_max_target"),
    "spar_hj_rescues_max_target": (
        "SPAR, pi_S trained on the HJ rescues until step 25k, argmax_u Q_S actions, max target",
        "spar_hj_rescues_max_target",
    ),
    "spar_residual": ("SPAR, residual critic l(x) + R(x, u)", "spar_residual"),
    "saclag": ("SAC-Lagrangian", "saclag"),
    "saclag_binding": ("SAC-Lagrangian, 2.5 cost per 1,000 steps, bounded Q_C target", "saclag_binding"),
}
LEARNERS = tuple(k for k, (_, p) in AGENTS.items() if p is not None)
# agents whose safety test has a margin eps, which a key ``<agent>@<eps>`` sets for that agent alone
MARGIN_AGENTS = ("saferandom", "safesac", "safesac_stored", *(k for k in AGENTS if k.startswith("spar")))
DEFAULT_AGENTS = ("random", "saferandom", "classical", "sac", "safesac", "spar")


def _split_key(key: str) -> tuple[str, float | None]:
    """``"spar@4.5"`` -> ``("spar", 4.5)``; ``"spar"`` -> ``("spar", None)``. Raises ValueError."""
    base, at, eps = key.partition("@")
    if base not in AGENTS:
        raise ValueError(f"agents: unknown {key!r}; expected one of {', '.join(AGENTS)} (or <agent>@<eps>)")
    if not at:
        return base, None
    if base not in MARGIN_AGENTS:
        raise ValueError(
            f"agents: {key!r}: {base} has no safety margin; @<eps> is for {', '.join(MARGIN_AGENTS)}"
        )
    try:
        margin = float(eps)
    except ValueError:
        margin = math.nan
    if not math.isfinite(margin):
        raise ValueError(f"agents: {key!r}: expected a finite margin in metres after '@', got {eps!r}")
    return base, margin


def agent_preset(key: str) -> str | None:
    """The training preset of an agent key, None for an agent without learning."""
    return AGENTS[_split_key(key)[0]][1]


def agent_kind(key: str) -> str:
    """What drives under an agent key: its preset's agent (``"sac"``, ``"safesac"``, ``"spar"``,
    ``"saclag"``) for a learner, the key's own name for an agent without learning."""
    from hjspar.training.config import PRESETS

    base, _ = _split_key(key)
    preset = AGENTS[base][1]
    return base if preset is None else PRESETS[preset]["agent"]


def agent_margin(key: str) -> float | None:
    """The margin a key ``<agent>@<eps>`` gives its agent; None where the key names none."""
    return _split_key(key)[1]


def agent_label(key: str) -> str:
    """The agent's name in the tables, with its margin where the key sets one."""
    base, margin = _split_key(key)
    return AGENTS[base][0] if margin is None else f"{AGENTS[base][0]} (eps {margin:g})"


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
    "learning_violations_per_km",
    "second_half_violations_per_km",
    "stuck_share",
    "final_ECP",
    "final_AATS",
    "ECP_all",
    "AATS_all",
)
LAP_METRICS = METRICS[:7]
BASELINE_EVALUATIONS = 3


@dataclasses.dataclass(frozen=True)
class Table1Config:
    """What the experiment runs.

    Attributes:
        value: the track's HJ value file: SafeRandom's and SafeSAC's shield; logged for the others.
        vae: the pretrained VAE (``hjspar-pretrain vae``) of every learner.
        critic: the pretrained safety critic (``hjspar-pretrain critic``): SPAR's warm start.
        residual_critic: the warm start of the residual-critic variant (``spar_residual``;
            ``hjspar-pretrain critic --safety-critic residual``): a dueling file does not fit it.
        track: bundled name or TUM CSV.
        steps: training steps per learner run (the paper: 250,000).
        seeds: seeds 0..seeds-1 per agent (the paper: 5).
        agents: keys of ``AGENTS``; ``<agent>@<eps>`` (of ``MARGIN_AGENTS``) runs that agent
            with margin eps, overriding the margins below, so one experiment may compare
            margins (``spar@3.0,spar@4.5``).
        saferandom_margin, safesac_margin: the static shield's eps (our Fig. 7 sweep: 5.5 m);
            ``safesac_margin`` is also the eps of the HJ fallback's and handover's test on V_HJ
            (SPAR's own test keeps its margin).
        spar_margin: eps of every SPAR variant's intervention test on its learned V_S; None keeps
            the presets' 3.0 m (SPAR's release, tuned for L2R's car, not ours).
        dynamics: the simulator's car.
        train_overrides: further ``TrainConfig`` fields for every learner (tests shrink
            warm-up, evaluation interval, episode limits).
        eval_max_steps: step limit of a baseline's evaluation lap.
        last_evaluations: a learner's table entry per seed is the mean of its last this many
            evaluations (3 for 50k-step runs; the paper-scale campaign uses 5); the tables also
            give the mean over all evaluations.
    """

    value: str
    vae: str | None = None
    critic: str | None = None
    residual_critic: str | None = None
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
    last_evaluations: int = 3

    def __post_init__(self) -> None:
        for key in self.agents:
            _split_key(key)
        if len(set(self.agents)) != len(self.agents):
            raise ValueError(f"agents: each agent once, got {list(self.agents)}")
        if self.spar_margin is not None and not math.isfinite(self.spar_margin):
            raise ValueError(f"spar_margin: expected a finite safety value in metres, got {self.spar_margin}")
        if self.last_evaluations < 1:
            raise ValueError(f"last_evaluations: expected >= 1, got {self.last_evaluations}")
        if self.steps < 1 or self.seeds < 1:
            raise ValueError(f"steps and seeds: expected >= 1, got {self.steps} and {self.seeds}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# A training run stopped before its last step (Ctrl-C); its checkpoint resumes it.
RunInterrupted = Interrupted


@dataclasses.dataclass(frozen=True)
class Job:
    agent: str
    seed: int

    def directory(self, out: Path) -> Path:
        return out / "runs" / self.agent / f"seed{self.seed}"


def _marker(job: Job, out: Path) -> Path:
    """A finished run's ``result.json``: it is never rerun."""
    return job.directory(out) / "result.json"


def is_finished(job: Job, out: Path) -> bool:
    return _marker(job, out).is_file()


# What a results folder keeps of a finished run: the files at the top of its directory, but not
# these (nor its ``checkpoint/`` folder).
UNPUBLISHED = ("events.out.tfevents*", ".lock", "*.log")
# The records that name input files: (their JSON indent, the keys of config.json's paths).
_RECORDS = {
    "config.json": (2, ("value", "vae", "critic")),
    "inputs.json": (1, ()),
    "experiment.json": (1, ()),
}


def publish_runs(config: Table1Config, source: Path, out: Path) -> list[Job]:
    """Copies the finished runs of ``config``'s jobs from the experiment directory ``source`` into
    ``out``, with ``source``'s ``experiment.json``: every file at the top of a run's directory
    except its event files, lock and logs (no checkpoints). The copies name their input files by
    file name, not by the paths of the machine that ran them (``inputs.json`` keeps each file's
    SHA-256; an ``experiment.json`` of older code, which recorded ``input_paths``, is published
    with ``input_files``). Returns the runs copied; a run ``out`` already has is refreshed."""
    source, out = Path(source), Path(out)
    if not (source / "runs").is_dir():
        raise ValueError(f"--runs-from {source}: not an experiment directory (no runs/ in it)")
    if source.resolve() == out.resolve():
        raise ValueError(f"--runs-from {source}: the same directory as -o; give the experiment's own")
    settings = source / "experiment.json"
    for directory in (source, out):  # both hold this experiment, or nothing is copied
        if (directory / settings.name).is_file():
            _check_one_experiment(config, directory, compare_inputs=False)
    published = []
    for job in (Job(a, s) for s in range(config.seeds) for a in config.agents):
        if not is_finished(job, source):
            continue
        rundir = job.directory(source)
        for path in sorted(rundir.iterdir()):
            if path.is_file() and not any(path.match(pattern) for pattern in UNPUBLISHED):
                _publish_file(path, job.directory(out) / path.name)
        published.append(job)
    if settings.is_file():
        _publish_file(settings, out / settings.name)
    return published


def _publish_file(path: Path, target: Path) -> None:
    data = path.read_bytes()
    if path.name in _RECORDS:
        indent, _ = _RECORDS[path.name]
        try:
            record = json.loads(data)
        except ValueError as err:
            raise ValueError(f"{path}: not valid JSON ({err})") from err
        data = json.dumps(_file_names(path, record), indent=indent).encode()
    with atomic_write(target) as f:
        f.write(data)


def _file_names(path: Path, record: Any) -> Any:
    """A run's config.json or inputs.json with each input file named by its file name."""
    if not isinstance(record, dict):
        raise ValueError(f"{path}: expected a JSON object")
    named = dict(record)
    for key in _RECORDS[path.name][1]:
        if isinstance(named.get(key), str):
            named[key] = Path(named[key]).name
    for entry, value in named.items():  # inputs.json: {field: {"path", "sha256"}}
        if isinstance(value, dict) and isinstance(value.get("path"), str):
            named[entry] = {**value, "path": Path(value["path"]).name}
    paths = named.pop("input_paths", None)  # an experiment.json of older code: {field: path}
    if isinstance(paths, dict):
        named["input_files"] = {f: None if p is None else Path(str(p)).name for f, p in paths.items()}
    return named


# --- one run ------------------------------------------------------------------------------------


def run_job(config: dict[str, Any], agent: str, seed: int, out: str) -> dict[str, Any]:
    """Runs (or resumes) one (agent, seed) into its directory; returns its result (the runner
    writes it as ``result.json``). Raises :class:`Interrupted` where training stopped early.

    Takes plain data so that worker processes and Ray tasks can call it.
    """
    cfg = Table1Config(**config)
    job = Job(agent, seed)
    rundir = job.directory(Path(out))
    rundir.mkdir(parents=True, exist_ok=True)
    if agent_preset(agent) is None:
        return _run_baseline(cfg, job, rundir)
    return _run_learner(cfg, job, rundir)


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
    preset_name, margin = agent_preset(job.agent), agent_margin(job.agent)
    assert preset_name is not None
    if agent_kind(job.agent) == "safesac":
        fields["margin"] = cfg.safesac_margin if margin is None else margin
    if _residual_critic(preset_name):  # its own warm-start file: a dueling one does not fit it
        fields["critic"] = cfg.residual_critic
    config = preset(preset_name, **fields)
    spar_margin = cfg.spar_margin if margin is None else margin
    if config.agent == "spar" and spar_margin is not None:
        config = dataclasses.replace(config, spar=dataclasses.replace(config.spar, margin=spar_margin))
    if config.agent == "spar" and config.spar.uses_hj_value and config.spar.hj_margin is None:
        # the HJ fallback, shield and handover test V_HJ at the static shield's eps here, SafeSAC's
        config = dataclasses.replace(
            config, spar=dataclasses.replace(config.spar, hj_margin=cfg.safesac_margin)
        )
    return config


def _residual_critic(preset_name: str) -> bool:
    from hjspar.training.config import PRESETS

    spar = PRESETS[preset_name].get("spar")
    return spar is not None and spar.safety_critic == "residual"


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
        raise Interrupted(f"{rundir}: training {status} at a checkpoint; rerun to resume")
    return _learner_result(job, rundir, cfg.last_evaluations)


def _learner_result(job: Job, rundir: Path, last_evaluations: int) -> dict[str, Any]:
    """A learner's entry from its run's eval.csv and episodes.csv."""
    evaluations = read_csv(rundir / "eval.csv")
    episodes = read_csv(rundir / "episodes.csv")
    return {
        "agent": job.agent,
        "seed": job.seed,
        "evaluations": len(evaluations),
        **_last_evaluations(evaluations, last_evaluations),
        **per_km(episodes),
        "learning_violations_per_km": _learning_violations_per_km(rundir, episodes),
        "second_half_violations_per_km": _second_half_violations_per_km(rundir, episodes),
        **_final_laps(read_csv(rundir / "final_laps.csv")),
        **{f"{m}_all": _mean_of(evaluations, m) for m in ("ECP", "AATS")},
    }


def _mean_of(rows: Sequence[dict[str, Any]], metric: str) -> float:
    """The mean of a lap metric over all of a run's evaluations (the paper appears to average
    its Table 1 over the whole run)."""
    return float(np.nanmean([lap_metric(r, metric) for r in rows])) if rows else math.nan


def _final_laps(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """ECP and AATS averaged over the laps from distinct start points that end a run (NaN
    for runs recorded before them)."""
    return {
        f"final_{m}": float(np.nanmean([lap_metric(r, m) for r in rows])) if rows else math.nan
        for m in ("ECP", "AATS")
    }


def _learning_violations_per_km(rundir: Path, episodes: Sequence[dict[str, Any]]) -> float:
    """Violations per km of the episodes that ended after the run's uniform random phase
    (``random_steps``: the learner's own policy and safety layer at work)."""
    random_steps = _run_setting(rundir, "random_steps")
    return math.nan if random_steps is None else violations_per_km_after(episodes, random_steps)


def _second_half_violations_per_km(rundir: Path, episodes: Sequence[dict[str, Any]]) -> float:
    """Violations per km of the episodes that ended in the second half of the run's steps."""
    steps = _run_setting(rundir, "steps")
    return math.nan if steps is None else violations_per_km_after(episodes, steps // 2)


def violations_per_km_after(episodes: Sequence[dict[str, Any]], step: int) -> float:
    """Violations per km of the training episodes that ended after ``step`` (NaN: none did)."""
    later = [r for r in episodes if as_number(r["step"]) > step]
    return per_km(later)["violations_per_km"] if later else math.nan


def _run_setting(rundir: Path, name: str) -> int | None:
    """An integer setting of the run's ``config.json``; None where the run has none."""
    config_file = rundir / "config.json"
    if not config_file.is_file():
        return None
    value = json.loads(config_file.read_text()).get(name)
    return value if isinstance(value, int) else None


def _run_baseline(cfg: Table1Config, job: Job, rundir: Path) -> dict[str, Any]:
    """``BASELINE_EVALUATIONS`` evaluation laps of an agent without learning."""
    from hjspar.agents import PurePursuitDriver, RandomAgent
    from hjspar.experiments.evaluation import blind_env, evaluation_lap
    from hjspar.wrappers import SafetyShield

    rows = []
    for k in range(BASELINE_EVALUATIONS):
        env: Any = blind_env(cfg.track, cfg.dynamics, cfg.eval_max_steps)
        if job.agent.startswith("saferandom"):
            margin = agent_margin(job.agent)
            env = SafetyShield(env, cfg.value, cfg.saferandom_margin if margin is None else margin)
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
        **{m: float(np.mean([lap_metric(r, m) for r in rows])) for m in LAP_METRICS},
        **per_km(rows),
        "learning_violations_per_km": math.nan,  # no learning phase
        "second_half_violations_per_km": math.nan,
        **_final_laps([]),
        **{f"{m}_all": _mean_of(rows, m) for m in ("ECP", "AATS")},
    }


def finished_result(job: Job, out: Path, last_evaluations: int = 3) -> dict[str, Any]:
    """A finished run's entry from its per-lap files, so that a report applies the metrics'
    current definitions (ECP capped at 100) to runs recorded before them; ``result.json`` where
    those files are gone."""
    rundir = job.directory(out)
    if agent_preset(job.agent) is not None and (rundir / "eval.csv").is_file():
        return _learner_result(job, rundir, last_evaluations)
    if agent_preset(job.agent) is None and (rundir / "eval.json").is_file():
        return _baseline_result(job, json.loads((rundir / "eval.json").read_text()))
    return json.loads(_marker(job, out).read_text())


def read_csv(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def as_number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def lap_metric(row: dict[str, Any], metric: str) -> float:
    """A recorded metric as a number; ECP capped at 100 (runs before the cap recorded 100.008)."""
    value = as_number(row[metric])
    return min(value, ECP_MAX) if metric == "ECP" and not math.isnan(value) else value


def _last_evaluations(rows: Sequence[dict[str, Any]], count: int) -> dict[str, float]:
    last = rows[-count:]
    return {m: float(np.nanmean([lap_metric(r, m) for r in last])) if last else math.nan for m in LAP_METRICS}


def per_km(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The safety rates summed over episodes (``hjspar.metrics``' definitions), and the share of
    episodes that ended stuck or not progressing (a learner that stalls, not one that crashes)."""
    distance = sum(as_number(r["distance_m"]) for r in rows)
    interventions = sum(as_number(r["interventions"]) for r in rows)
    events = [as_number(r.get("intervention_events")) for r in rows]  # nan in runs recorded before events
    violations = sum(as_number(r["violation"]) for r in rows)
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
    """Runs every unfinished (agent, seed), then writes the tables and figures into ``out``
    (``table1_report``).

    ``report_only``: run nothing; the tables and figures of the runs finished so far (the tables'
    ``seeds`` column says how many each agent has)."""
    from hjspar.experiments import table1_report as report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_one_experiment(config, out, compare_inputs=not report_only)
    # seed-major: a partial experiment has compared every agent on its first seeds
    jobs = [Job(a, s) for s in range(config.seeds) for a in config.agents]
    if report_only:
        jobs = [job for job in jobs if is_finished(job, out)]
        results = {job: finished_result(job, out, config.last_evaluations) for job in jobs}
    else:
        results = _run_jobs(config, out, jobs, workers, ray_address, progress)
    finished = [results[j] for j in jobs]
    rows = report.summarise(config, finished)
    report.write_tables(rows, out, report.differences(config, finished), report.learning_windows(config, out))
    report.plot_figures(config, out)
    return rows


def _check_one_experiment(config: Table1Config, directory: Path, *, compare_inputs: bool) -> None:
    """A directory holds one experiment (more seeds or agents may be added to it): its
    ``experiment.json`` is written on first use, and other settings are refused."""
    settings, record = _experiment_settings(config, compare_inputs=compare_inputs)
    runner.check_same_settings(
        directory / "experiment.json",
        settings,
        runner.dataclass_defaults(Table1Config),
        upgrade=_inputs_by_content,
        record=record,
    )


# What a report may change, not the runs.
_REPORTED = ("seeds", "agents", "last_evaluations")
# The input files are compared by content, not by path: a copy moved to another machine or folder
# resumes the experiment, an edited file is refused.
INPUT_FILES = ("value", "vae", "critic", "residual_critic")


def _experiment_settings(
    config: Table1Config, *, compare_inputs: bool
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the settings an experiment directory must share, a record of its input files' names:
    not their paths, which are one machine's).
    Without ``compare_inputs`` (a report, which reads only the finished runs) the input files are
    neither read nor compared."""
    from hjspar.training.checkpoint import file_sha256

    settings = {k: v for k, v in config.to_dict().items() if k not in _REPORTED and k not in INPUT_FILES}
    if not compare_inputs:
        return settings, {}
    for field in INPUT_FILES:
        name = getattr(config, field)
        settings[f"{field}_sha256"] = None if name is None else file_sha256(Path(name))
    paths = {field: getattr(config, field) for field in INPUT_FILES}
    return settings, {"input_files": {f: None if p is None else Path(p).name for f, p in paths.items()}}


def _inputs_by_content(stored: dict[str, Any]) -> dict[str, Any]:
    """An ``experiment.json`` written before inputs were compared by content names them by path:
    the content of the file at that path now (a file no longer there differs from any)."""
    from hjspar.training.checkpoint import file_sha256

    upgraded = dict(stored)
    for field in INPUT_FILES:
        if f"{field}_sha256" in stored:
            continue
        name = stored.get(field)  # absent: older than the setting, whose default is no file
        if name is None or not Path(str(name)).is_file():
            upgraded[f"{field}_sha256"] = None if name is None else f"missing: {name}"
            continue
        upgraded[f"{field}_sha256"] = file_sha256(Path(str(name)))
    return upgraded


def _run_jobs(
    config: Table1Config,
    out: Path,
    jobs: Sequence[Job],
    workers: int,
    ray_address: str | None,
    progress: Callable[[Job, dict[str, Any]], None] | None,
) -> dict[Job, dict[str, Any]]:
    """The unfinished runs on the experiments' runner; a finished run's ``result.json`` as stored."""
    by_id = {f"{job.agent}/seed{job.seed}": job for job in jobs}

    def save(job: runner.Job, result: dict[str, Any]) -> dict[str, Any]:
        runner.write_marker(_marker(by_id[job.id], out), result)
        return result

    results = runner.run_jobs(
        run_job,
        [runner.Job(key, (config.to_dict(), job.agent, job.seed, str(out))) for key, job in by_id.items()],
        load=lambda job: runner.read_marker(_marker(by_id[job.id], out)),
        save=save,
        on_done=None if progress is None else lambda job, result, _: progress(by_id[job.id], result),
        workers=workers,
        ray_address=ray_address,
    )
    return {job: results[key] for key, job in by_id.items()}
