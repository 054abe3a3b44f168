"""The training loop of SAC, SafeSAC and SPAR (one update per environment step after warm-up).

Per step: pick the action for the current observation vector (encoded once, at the previous
step) -- uniform exploration for the first ``random_steps``, then the learner's --, let the
safety layer intervene (the learner's own, SPAR's learned critic, through the learner protocol
``hjspar.agents.base.Learner``; or SafeSAC's HJ shield inside the env), step, encode the next
frame once with the frozen VAE, store the transition (the safety policy's only if
``store_interventions``), write the penalty over the previous transition when an intervention
starts, and update (from ``warmup_steps`` on). Every ``eval_interval`` steps, and at the end of
the run, one deterministic lap from the start line on a separate env
(``hjspar.experiments.evaluation.evaluation_lap``) goes to RUNDIR/eval.csv. Interventions are
counted per step and per event (a maximal run of intervened steps).

RUNDIR holds ``config.json``, ``inputs.json`` (the hashes of the value, VAE and critic files and
of the training code), ``eval.csv``, ``episodes.csv``, ``final_laps.csv`` (the laps from distinct
start points at the end), TensorBoard events and ``checkpoint/`` (networks, optimisers, replay
buffer, RNG states and the current episode; ``training/checkpoint.py``: nothing in it is
unpickled). The simulator's state cannot be set directly, so a checkpoint keeps the current
episode's reset RNG state and actions; resuming replays them (the simulator is deterministic) and
continues exactly. One process at a time writes a run (a lock on ``RUNDIR/.lock``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import shutil
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hjspar._atomic import atomic_write
from hjspar.agents.base import EXPLORATION_HIGH, EXPLORATION_LOW, Decision, Learner
from hjspar.agents.sac import SAC
from hjspar.agents.saclag import SACLag
from hjspar.agents.spar import SPAR
from hjspar.envs.racing_env import RacingEnv
from hjspar.experiments.evaluation import evaluation_lap
from hjspar.metrics import episode_completion, interventions_per_km, violations_per_km
from hjspar.nn.features import FeatureExtractor, load_vae, select_device
from hjspar.nn.networks import ACTION_DIM, OBSERVATION_DIM
from hjspar.nn.vae import VAE
from hjspar.training.checkpoint import (
    RunLock,
    check_inputs,
    check_resumable,
    has_checkpoint,
    input_hashes,
    read_checkpoint,
    record_inputs,
    training_code,
    write_checkpoint,
)
from hjspar.training.config import TrainConfig
from hjspar.training.diagnostics import GAP_COLUMNS, L_EDGES, SPEED_EDGES, binned_gap, read_gap_rows
from hjspar.training.env_worker import EncodedEnv, EnvWorker, StepResult
from hjspar.training.logger import Progress, ScalarWriter, write_csv
from hjspar.training.replay import Batch, ReplayBuffer

EVAL_COLUMNS = (
    "step",
    "ECP",
    "AATS",
    "interventions_per_km",
    "intervention_events_per_km",
    "violations_per_km",
    "ED",
    "ADE",
    "TrA",
    "TrE",
    "MS",
    "return",
    "length",
    "interventions",
    "intervention_events",
    "violation",
    "distance_m",
    "termination",
    "train_interventions_per_km",
    "train_intervention_events_per_km",
    "train_violations_per_km",
    "train_episodes",
)
FINAL_LAP_COLUMNS = ("start_s", *EVAL_COLUMNS[: EVAL_COLUMNS.index("train_interventions_per_km")])
EPISODE_COLUMNS = (
    "step",
    "return",
    "length",
    "ECP",
    "distance_m",
    "interventions",
    "intervention_events",
    "hj_control_steps",
    "violation",
    "termination",
)

__all__ = ["Trainer", "build_train_env", "f1_scores", "make_env"]


def f1_scores(predicted: np.ndarray, actual: np.ndarray) -> dict[str, float]:
    """Precision, recall and F1 of boolean predictions (the positive class: unsafe)."""
    predicted, actual = np.asarray(predicted, bool), np.asarray(actual, bool)
    tp = float(np.sum(predicted & actual))
    precision = tp / max(float(np.sum(predicted)), 1.0) if predicted.any() else math.nan
    recall = tp / float(np.sum(actual)) if actual.any() else math.nan
    if math.isnan(precision) or math.isnan(recall) or precision + recall == 0:
        f1 = 0.0 if (predicted.any() or actual.any()) else math.nan
    else:
        f1 = 2 * precision * recall / (precision + recall)
    return {"precision": precision, "recall": recall, "f1": f1}


def make_env(config: TrainConfig, mode: str, value: Any = None) -> Any:
    """The racing env of a run (``mode`` "train" or "eval"), in the HJ shield for SafeSAC."""
    env = RacingEnv(
        track=config.track,
        mode=mode,
        dynamics=config.dynamics,
        camera_width=config.camera_width,
        camera_height=config.camera_height,
        max_steps=config.max_episode_steps if mode == "train" else config.eval_max_steps,
        laps=1,
    )
    if config.agent == "safesac":
        from hjspar.wrappers import SafetyShield

        return SafetyShield(env, value, margin=config.margin)
    return env


def build_train_env(config: TrainConfig, vae_state: dict[str, torch.Tensor], latent_dim: int) -> EncodedEnv:
    """The training env and its frozen encoder from plain data: what the env worker process runs."""
    torch.set_num_threads(config.torch_threads)
    value = None
    if config.agent == "safesac" and config.value is not None:
        from hjspar.track_value import load_track_value

        value = load_track_value(config.value)
    vae = VAE(latent_dim)
    vae.load_state_dict(vae_state)
    device = select_device(config.device)
    return EncodedEnv(make_env(config, "train", value), FeatureExtractor(vae, device))


@dataclasses.dataclass
class Episode:
    """The running training episode: what the next step needs, and how to rebuild it on resume."""

    reset_kwargs: dict[str, Any]  # {"seed": s} or {"rng_state": ...}: how its reset was drawn
    env_actions: list[np.ndarray]  # the actions passed to env.step so far (for a replay)
    obs: np.ndarray  # the current observation vector
    l: float  # signed distance to the edge at the current state
    speed: float
    state: np.ndarray  # true [x, y, v, psi] (for the HJ value and the distance driven)
    previous_row: int | None = None  # replay row of the previous transition, if it was stored
    previous_intervened: bool = False  # whether the previous step was the safety policy's
    reward: float = 0.0
    length: int = 0
    interventions: int = 0  # intervened steps
    intervention_events: int = 0  # interventions: maximal runs of intervened steps
    hj_control_steps: int = 0  # intervened steps that applied the HJ safe control (SPAR's variants)
    distance_m: float = 0.0

    def to_state(self) -> dict[str, Any]:
        state = dataclasses.asdict(self)
        state["env_actions"] = np.asarray(self.env_actions, np.float32).reshape(-1, ACTION_DIM)
        return state


class Trainer:
    """Runs (or resumes) one training run into ``rundir``; see the module docstring."""

    def __init__(
        self, config: TrainConfig, rundir: str | Path, *, resume: bool = False, progress: bool = True
    ) -> None:
        self.config = config
        self.rundir = Path(rundir)
        self.checkpoint_dir = self.rundir / "checkpoint"
        if not resume and has_checkpoint(self.checkpoint_dir):
            raise ValueError(f"{self.rundir}: holds a checkpoint already; pass --resume or pick a new RUNDIR")
        if resume:
            check_resumable(self.checkpoint_dir)
        created = not self.rundir.exists()
        self._lock = RunLock(self.rundir)
        try:
            self._open(resume)
        except BaseException:
            self._lock.release()
            if created:  # a refused new run leaves no directory behind
                shutil.rmtree(self.rundir, ignore_errors=True)
            raise
        self.writer = ScalarWriter(self.rundir, purge_step=self.step if resume else None)
        self.progress_enabled = progress

    def _open(self, resume: bool) -> None:
        """Checks the input files against the run's record (a resume), loads them, builds the envs
        and the learner's state."""
        config = self.config
        self.inputs = input_hashes(config) | {"training_code": training_code()}
        if resume:
            check_inputs(self.rundir, self.inputs)
        torch.set_num_threads(config.torch_threads)
        self.device = select_device(config.device)
        self.value = self._load_value()
        self.eval_env = make_env(config, "eval", self.value)
        self.features = FeatureExtractor(self._load_encoder(), self.device)
        self.env = self._make_train_env()
        try:
            self._init_state(resume)
        except BaseException:
            self.env.close()
            raise

    def _init_state(self, resume: bool) -> None:
        config = self.config
        torch.manual_seed(config.seed)  # the networks' initial weights (a resume loads its own)
        self.learner = self._make_learner()
        self.buffer = ReplayBuffer(config.buffer_size, OBSERVATION_DIM, ACTION_DIM, seed=config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.step = 0
        self.eval_rows: list[dict[str, Any]] = []
        self.episode_rows: list[dict[str, Any]] = []
        self.totals = {
            "interventions": 0,
            "intervention_events": 0,
            "violations": 0,
            "distance_m": 0.0,
            "episodes": 0,
        }
        self.last_losses: dict[str, float] = {}
        self.action_log: list[np.ndarray] | None = None  # set to a list to record env actions (tests)
        self._critic_samples: list[tuple[float, float, float, float]] = []  # V_S, V_HJ, speed, l
        self.gap_rows: list[dict[str, Any]] = []
        self._stop_requested = False
        if resume:
            self.episode = self._restore()
            self.gap_rows = read_gap_rows(self.rundir / "critic_gap.csv", self.step)
        else:
            self.rundir.mkdir(parents=True, exist_ok=True)
            with atomic_write(self.rundir / "config.json", "w") as f:
                json.dump(config.to_dict(), f, indent=2)
            record_inputs(self.rundir, self.inputs)
            self.episode = self._start_episode({"seed": config.seed})

    # --- setup ----------------------------------------------------------------------------------

    def _load_value(self) -> Any:
        if self.config.value is None:
            return None
        from hjspar.track_value import load_track_value

        return load_track_value(self.config.value)

    def _load_encoder(self) -> VAE:
        if self.config.vae is not None:
            return load_vae(self.config.vae, self.device)
        print("note: no --vae given: a randomly initialised frozen encoder (for tests, not for results)")
        with torch.random.fork_rng():
            torch.manual_seed(self.config.seed)
            return VAE()

    def _make_train_env(self) -> EncodedEnv | EnvWorker:
        """In a worker process when the env step overlaps the update, else in this one."""
        if not self.config.overlap_env_step:
            return EncodedEnv(make_env(self.config, "train", self.value), self.features)
        vae = self.features.vae
        state = {k: v.detach().cpu() for k, v in vae.state_dict().items()}
        return EnvWorker(build_train_env, self.config, state, vae.latent_dim)

    def _make_learner(self) -> Learner:
        cfg = self.config
        if cfg.agent == "saclag":
            return SACLag(dataclasses.replace(cfg.saclag, sac=cfg.sac), self.features, self.device)
        if cfg.agent != "spar":
            return SAC(cfg.sac, self.features, self.device)
        spar = SPAR(
            dataclasses.replace(cfg.spar, sac=cfg.sac), self.features, self.device, cfg.steps, self.value
        )
        if cfg.warm_start and cfg.critic is not None:
            spar.load_pretrained(cfg.critic)
        return spar

    # --- episodes -------------------------------------------------------------------------------

    def _reset_env(self, reset_kwargs: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        """(observation vector, info) of a reset drawn as ``reset_kwargs`` says."""
        if "seed" in reset_kwargs:
            return self.env.reset(seed=int(reset_kwargs["seed"]))
        return self.env.reset(rng_state=reset_kwargs["rng_state"])

    def _start_episode(self, reset_kwargs: dict[str, Any]) -> Episode:
        obs, info = self._reset_env(reset_kwargs)
        return Episode(
            reset_kwargs=reset_kwargs,
            env_actions=[],
            obs=obs,
            l=float(info["lx"]),
            speed=float(info["speed"]),
            state=np.asarray(info["state"], np.float64),
        )

    def _next_reset_kwargs(self) -> dict[str, Any]:
        return {"rng_state": self.env.rng_state()}

    # --- one step -------------------------------------------------------------------------------

    def _choose(self, ep: Episode) -> Decision:
        """The action passed to env.step: uniform exploration (floored by the anti-stall rule, no
        safety layer of the learner's) for the first ``random_steps``, then the learner's
        decision on its own action."""
        obs = ep.obs
        if self.step < self.config.random_steps:
            action = self.rng.uniform(EXPLORATION_LOW, EXPLORATION_HIGH).astype(np.float32)
            return Decision(self.learner.anti_stall.apply(action, float(obs[-1])), False, math.nan)
        action = self.learner.act_features(obs)
        return self.learner.decide(obs, action, self.step, state=ep.state, l=ep.l)

    def _sample(self) -> Batch:
        """A minibatch, with the rescue states of SPAR's ``rescue_batch`` variant."""
        cfg = self.config
        rescues = cfg.spar.rescue_batch if cfg.agent == "spar" else 0
        return self.buffer.sample(cfg.sac.batch_size, self.device, rescue_states=rescues)

    def _update(self, batch: Batch) -> None:
        self.last_losses = self.learner.update(batch, self.step + 1)

    def train_step(self) -> None:
        cfg, ep = self.config, self.episode
        decision = self._choose(ep)
        env_action = decision.action
        if self.action_log is not None:
            self.action_log.append(env_action.copy())
        learns = self.step >= cfg.warmup_steps
        result: StepResult
        if learns and cfg.overlap_env_step:
            # the env worker steps the simulator and encodes the frame on the other core meanwhile
            batch = self._sample()
            self.env.step_async(env_action)
            self._update(batch)
            result = self.env.step_wait()
        else:
            result = self.env.step(env_action)
        next_vec, reward, terminated, truncated, info = result
        applied = np.asarray(info.get("applied_action", env_action), np.float32)
        intervened = bool(info.get("intervened", decision.intervened))  # SafeSAC's shield, or SPAR's
        self._store(ep, applied, reward, next_vec, terminated, info, intervened)
        self._record_critic_sample(decision.value, ep)

        state = np.asarray(info["state"], np.float64)
        ep.env_actions.append(env_action.copy())
        ep.distance_m += float(np.linalg.norm(state[:2] - ep.state[:2]))
        ep.obs, ep.l, ep.speed, ep.state = next_vec, float(info["lx"]), float(info["speed"]), state
        ep.reward, ep.length = ep.reward + reward, ep.length + 1
        ep.interventions += int(intervened)
        ep.intervention_events += int(intervened and not ep.previous_intervened)
        ep.hj_control_steps += int(decision.hj_control)
        ep.previous_intervened = intervened
        if learns and not cfg.overlap_env_step:
            self._update(self._sample())  # this transition too
        self.step += 1
        if terminated or truncated:
            self._end_episode(info)

    def _store(
        self,
        ep: Episode,
        applied: np.ndarray,
        reward: float,
        next_vec: np.ndarray,
        terminated: bool,
        info: dict[str, Any],
        intervened: bool,
    ) -> None:
        """Stores the transition (unless it is the safety policy's and those are not kept) and,
        when this step starts an intervention (every intervened step with ``penalty_per="step"``),
        writes the penalty over the previous transition of the episode."""
        cfg = self.config
        starts = intervened and (cfg.penalty_per == "step" or not ep.previous_intervened)
        if starts and cfg.penalty is not None and ep.previous_row is not None:
            self.buffer.set_reward(ep.previous_row, cfg.penalty(ep.speed))
        ep.previous_row = None
        if intervened and not cfg.store_interventions:
            return
        failure = bool(terminated and info["violation"])
        row = (ep.obs, applied, reward, next_vec, terminated, ep.l, float(info["lx"]), intervened, failure)
        ep.previous_row = self.buffer.add(*row, cost=float(info["cost"]))

    def _record_critic_sample(self, learned_value: float, ep: Episode) -> None:
        """(learned V_S, HJ value, speed, l) at the state the action was chosen in, for the
        critic's F1 and the binned V_S - V_HJ (``hjspar.training.diagnostics``)."""
        if math.isfinite(learned_value) and self.value is not None:
            hj = float(self.value.interpolate(ep.state[None])[0])
            self._critic_samples.append((learned_value, hj, ep.speed, ep.l))

    def _end_episode(self, info: dict[str, Any]) -> None:
        ep = self.episode
        violation = bool(info["violation"])
        self.totals["interventions"] += ep.interventions
        self.totals["intervention_events"] += ep.intervention_events
        self.totals["violations"] += int(violation)
        self.totals["distance_m"] += ep.distance_m
        self.totals["episodes"] += 1
        ecp = episode_completion(float(info["progress_m"]), self.env.track_length)
        row = {
            "step": self.step,
            "return": ep.reward,
            "length": ep.length,
            "ECP": ecp,
            "distance_m": ep.distance_m,
            "interventions": ep.interventions,
            "intervention_events": ep.intervention_events,
            "hj_control_steps": ep.hj_control_steps,
            "violation": int(violation),
            "termination": info["termination"],
        }
        self.episode_rows.append(row)
        self.writer.scalars(
            {"episodic_return": ep.reward, "episodic_length": ep.length, "episode_ECP": ecp},
            self.step,
            "charts/",
        )
        self.episode = self._start_episode(self._next_reset_kwargs())

    # --- evaluation -----------------------------------------------------------------------------

    def evaluate(self) -> dict[str, Any] | None:
        """One deterministic lap from the start line on the eval env (``evaluation_lap``);
        appends to eval.csv. Returns None (nothing recorded) when Ctrl-C cuts it short."""
        lap = evaluation_lap(
            self.eval_env, self.learner, self.config.seed, should_stop=lambda: self._stop_requested
        )
        if lap is None:
            return None
        totals = self.totals
        row: dict[str, Any] = {k: v for k, v in lap.items() if k in EVAL_COLUMNS}
        row.update(
            step=self.step,
            length=lap["steps"],
            train_interventions_per_km=interventions_per_km(totals["interventions"], totals["distance_m"]),
            train_intervention_events_per_km=interventions_per_km(
                totals["intervention_events"], totals["distance_m"]
            ),
            train_violations_per_km=violations_per_km(totals["violations"], totals["distance_m"]),
            train_episodes=totals["episodes"],
        )
        self.eval_rows.append(row)
        write_csv(self.rundir / "eval.csv", self.eval_rows, EVAL_COLUMNS)
        self.writer.scalars({f"eval_{k}": row[k] for k in ("ECP", "AATS", "return")}, self.step, "charts/")
        self.writer.scalars(
            {
                "eval_interventions_per_km": row["interventions_per_km"],
                "eval_intervention_events_per_km": row["intervention_events_per_km"],
                "intervention_events_per_km": row["train_intervention_events_per_km"],
                "eval_violations_per_km": row["violations_per_km"],
                "interventions_per_km": row["train_interventions_per_km"],
                "violations_per_km": row["train_violations_per_km"],
            },
            self.step,
            "safety/",
        )
        return row

    # --- logging --------------------------------------------------------------------------------

    def _log(self, steps_per_second: float) -> dict[str, float]:
        self.writer.scalars({"SPS": steps_per_second}, self.step, "charts/")
        self.writer.scalars(
            {k: v for k, v in self.last_losses.items() if not k.startswith("safety")}, self.step, "losses/"
        )
        safety = {k: v for k, v in self.last_losses.items() if k.startswith("safety")}
        if self._critic_samples:
            learned, hj, speed, l = np.asarray(self._critic_samples).T
            margin = self.config.spar.margin
            scores = f1_scores(learned <= margin, hj <= margin)
            safety.update({f"critic_{k}": v for k, v in scores.items()})
            safety["critic_value_error"] = float(np.mean(np.abs(learned - hj)))
            self._log_critic_gap(learned - hj, speed, l)
            self._critic_samples.clear()
        self.writer.scalars(safety, self.step, "safety/")
        self.writer.flush()
        status = {"episodes": self.totals["episodes"]}
        if self.eval_rows:
            status["eval_ECP"] = self.eval_rows[-1]["ECP"]
        return status

    def _log_critic_gap(self, gap: np.ndarray, speed: np.ndarray, l: np.ndarray) -> None:
        rows = binned_gap(gap, speed, SPEED_EDGES, self.step, "speed")
        rows += binned_gap(gap, l, L_EDGES, self.step, "l")
        self.gap_rows += rows
        write_csv(self.rundir / "critic_gap.csv", self.gap_rows, GAP_COLUMNS)
        self.writer.scalars({f"{r['by']}_{r['bin']}": r["gap_mean"] for r in rows}, self.step, "critic_gap/")

    # --- the loop -------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _stop_on_interrupt(self) -> Iterator[None]:
        """Ctrl-C (SIGINT) asks the loop to stop after the current step and save."""

        def request_stop(signum: int, frame: Any) -> None:
            self._stop_requested = True

        try:
            previous = signal.signal(signal.SIGINT, request_stop)
        except ValueError:  # not the main thread: no handler, Ctrl-C cannot reach us anyway
            yield
            return
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)

    def run(self, until: int | None = None, on_step: Callable[[Trainer], None] | None = None) -> str:
        """Trains to ``config.steps`` (or ``until``, then saves as an interruption would).

        Returns ``"done"``, ``"stopped"`` (``until`` reached) or ``"interrupted"`` (Ctrl-C); a
        checkpoint is written in every case.
        """
        cfg = self.config
        stop_at = cfg.steps if until is None else min(until, cfg.steps)
        progress = Progress(cfg.steps, self.step, self.progress_enabled)
        window_start, window_step = time.perf_counter(), self.step
        status = "done" if stop_at == cfg.steps else "stopped"
        with self._stop_on_interrupt():
            if self._evaluation_due():  # one an interruption cut short
                self.evaluate()
            while self.step < stop_at and not self._stop_requested:
                self.train_step()
                if on_step is not None:
                    on_step(self)
                if self._evaluation_due():
                    self.evaluate()
                if self.step % cfg.log_interval == 0:
                    now = time.perf_counter()
                    rate = (self.step - window_step) / max(now - window_start, 1e-9)
                    progress.update(self.step, self._log(rate))
                    window_start, window_step = now, self.step
                if self.step % cfg.checkpoint_interval == 0 and self.step < stop_at:
                    self.save_checkpoint()
            if self.step == cfg.steps and not self._stop_requested and not self._evaluated_now():
                self.evaluate()  # a run always ends evaluated, whatever --eval-interval
            if self.step == cfg.steps and not self._stop_requested and self._final_laps_due():
                self.run_final_laps()
            if self._stop_requested:
                status = "interrupted"
            self.save_checkpoint()  # inside: a second Ctrl-C cannot cut it short
        progress.close()
        self.writer.flush()
        return status

    def _final_laps_due(self) -> bool:
        return self.config.final_laps > 0 and not self.final_laps_path.is_file()

    @property
    def final_laps_path(self) -> Path:
        return self.rundir / "final_laps.csv"

    def run_final_laps(self) -> list[dict[str, Any]] | None:
        """``final_laps`` deterministic laps from distinct start points (``TrainConfig``), written
        to final_laps.csv once all are done; None (nothing written) when Ctrl-C cuts them short."""
        n, length = self.config.final_laps, self.eval_env.unwrapped.track_length
        rows = []
        for k in range(1, n + 1):
            start = k * length / (n + 1)
            lap = evaluation_lap(
                self.eval_env,
                self.learner,
                self.config.seed,
                should_stop=lambda: self._stop_requested,
                options={"s": start},
            )
            if lap is None:
                return None
            rows.append({"start_s": start, "step": self.step, "length": lap["steps"]} | lap)
        write_csv(self.final_laps_path, rows, FINAL_LAP_COLUMNS)
        return rows

    def _evaluated_now(self) -> bool:
        return bool(self.eval_rows) and self.eval_rows[-1]["step"] == self.step

    def _evaluation_due(self) -> bool:
        return self.step > 0 and self.step % self.config.eval_interval == 0 and not self._evaluated_now()

    def close(self) -> None:
        """Closes the logs and the envs (and so the env worker process)."""
        try:
            self.writer.close()
            self.env.close()
            self.eval_env.close()
        finally:
            self._lock.release()

    # --- checkpoints ----------------------------------------------------------------------------

    def save_checkpoint(self) -> Path:
        """Replay buffer first (its own file, named by step), then the state that names it."""
        self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
        replay_name = f"replay_{self.step:09d}.npz"
        self.buffer.save(self.checkpoint_dir / replay_name)
        write_csv(self.rundir / "episodes.csv", self.episode_rows, EPISODE_COLUMNS)
        tensors = {
            "learner": self.learner.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        }
        data = {
            "config": self.config.to_dict(),
            "replay_file": replay_name,
            "replay_rng": self.buffer.rng_state(),
            "exploration_rng": self.rng.bit_generator.state,
            "episode": self.episode.to_state(),
            "eval_rows": self.eval_rows,
            "episode_rows": self.episode_rows,
            "totals": self.totals,
            "critic_samples": self._critic_samples,  # the log window so far: resumed logs are exact
        }
        return write_checkpoint(self.checkpoint_dir, self.step, tensors, data)

    def _restore(self) -> Episode:
        tensors, state = read_checkpoint(self.checkpoint_dir)
        path = self.checkpoint_dir / "state.json"
        try:
            self.step = int(state["step"])
            self.learner.load_state_dict(tensors["learner"])
            self.buffer = ReplayBuffer.load(self.checkpoint_dir / state["replay_file"])
            self.buffer.rng.bit_generator.state = state["replay_rng"]
            self.rng.bit_generator.state = state["exploration_rng"]
            self.eval_rows, self.episode_rows = state["eval_rows"], state["episode_rows"]
            self.totals = state["totals"]
            self._critic_samples = [tuple(sample) for sample in state["critic_samples"]]
            episode = self._replay_episode(state["episode"])
        except (KeyError, TypeError, IndexError) as err:
            raise ValueError(f"{path}: an incomplete checkpoint ({type(err).__name__}: {err})") from err
        torch.set_rng_state(tensors["torch_rng"])
        if tensors["cuda_rng"]:
            torch.cuda.set_rng_state_all(tensors["cuda_rng"])
        return episode

    def _replay_episode(self, saved: dict[str, Any]) -> Episode:
        """Rebuilds the running episode: the same reset, then its actions (the sim is deterministic)."""
        obs, info = self._reset_env(saved["reset_kwargs"])
        for action in saved["env_actions"]:
            obs, _, terminated, truncated, info = self.env.step(action)
            if terminated or truncated:
                raise ValueError("resume: the replayed episode ended early (simulator not deterministic?)")
        reached = np.asarray(info["state"], np.float64)
        if not np.allclose(reached, saved["state"], atol=1e-6):
            raise ValueError(f"resume: replay reached {reached}, the checkpoint recorded {saved['state']}")
        fields = {k: v for k, v in saved.items() if k not in ("env_actions", "obs")}
        episode = Episode(env_actions=[a for a in saved["env_actions"]], obs=obs, **fields)
        if not np.allclose(episode.obs, saved["obs"], atol=1e-5):
            raise ValueError("resume: the re-encoded observation differs from the checkpoint's")
        return episode
