"""Safety critic pretraining (the paper's Sec. 5.1 and Table 3): SPAR's warm start.

0. With ``relabel``, replace the dataset's HJ labels (``hj_value``, ``safe_action``: those of the
   value it was collected with) by another value's at the records' states, e.g. the paper
   preset's: the same frames and actions, the warm start of a different static value.
1. Encode the dataset once with the frozen VAE (cached next to the output, keyed by the VAE's
   weights and the dataset's size).
2. Split by episode (held-out episodes never share frames with training ones).
3. Regress the dueling critic Q_S(x, u) = V_S(x) + A_S(x, u): V_S(x) onto the nominal model's HJ
   value of the record's *state*, and A_S(x, u) onto an advantage target at the record's action
   and at a fresh uniform action (10 epochs, as the paper). Regressing Q_S(x, a) with the executed
   action (the paper's sentence, and hjspar's warm start before the dueling critic) lets the
   action become a label: in a SafeRandom dataset the shield's bang-bang actions occur only where
   V < eps, so "braking" would read as "unsafe". The advantage target is
   - ``"hj"``: the nominal model's own, dt (<grad V, f(x, u)> - max_u' <grad V, f(x, u')>) <= 0,
     zero at the HJ safe control (Eq. 7's Hamiltonian over one control period), or
   - ``"zero"``: A_S near zero at every action (the value alone).
   With ``safety_critic="residual"`` (the release's later critic, Q_S = l(x) + R(x, u)) the same
   targets are fitted through R: R(x, u) onto V_HJ(x) - l(x) + A(x, u), at the record's action
   and at a fresh uniform action, with l(x) the record's ``lx`` (the signed distance to the edge
   that SPAR adds to R in training).
4. Optionally warm-start the safety actor pi_S (its mean action) by regression onto the HJ optimal
   safe action of the same records (hjspar's addition, ``actor_epochs``; the release pretrains
   only the critic: ``actor_epochs=0``).
5. Table 3: F1, precision and recall of classifying V_S <= 3, 4, 5 on the held-out records, the
   critic's Q_S(x, a) against the HJ value; the action gap Q_S(x, u_HJ) - Q_S(x, u_random) where
   V_HJ < eps, at initialisation, after this warm start and after the executed-action regression
   it replaces; optionally scores against simulator labels (``hjspar.pretrain.simulator_labels``),
   for the critic's V_S(x) = Q_S(x, pi_S(x)) and for the HJ value itself.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from hjspar import vehicle
from hjspar._atomic import atomic_write
from hjspar.agents.sac import make_adam
from hjspar.agents.spar import CRITIC_CLASSES, SafetyCritic, safety_q, save_safety_critic
from hjspar.nn.features import FeatureExtractor
from hjspar.nn.networks import DuelingQNetwork, QNetwork, ResidualQNetwork, SquashedGaussianActor
from hjspar.training.trainer import f1_scores

THRESHOLDS = (3.0, 4.0, 5.0)
PAPER_TABLE3 = {3.0: (0.65, 0.74, 0.59), 4.0: (0.83, 0.78, 0.88), 5.0: (0.96, 0.96, 0.96)}  # F1, P, R

__all__ = [
    "THRESHOLDS",
    "CriticPretrainConfig",
    "action_gap",
    "classification_table",
    "encode_dataset",
    "hj_advantage",
    "pretrain_critic",
]


@dataclasses.dataclass
class CriticPretrainConfig:
    """Attributes:
    epochs: regression passes over the training records (the paper: 10).
    advantage_target: ``"hj"`` (the nominal model's advantage; needs the value file) or
        ``"zero"`` (module docstring).
    safety_critic: ``"dueling"`` (V_S + A_S, SPAR's ``spar`` preset) or ``"residual"``
        (l(x) + R(x, u), the ``spar_residual`` preset's).
    actor_epochs: passes of the safety actor's regression onto the HJ safe action (0: none, the
        release).
    gap_margin: eps of the action-gap diagnostic (held-out records with V_HJ < eps).
    batch_size, lr: Adam minibatch and learning rate.
    validation_fraction: share of episodes held out for Table 3.
    simulator_states: held-out states labelled by simulator rollouts (0: skip; needs a value).
    simulator_horizon_s: seconds per simulator rollout.
    relabel: take V_HJ and the HJ safe action from the given value at the records' states
        instead of the dataset's recorded ones (module docstring, step 0).
    seed: split, initialisation, sampling.
    """

    epochs: int = 10
    advantage_target: str = "hj"
    safety_critic: str = "dueling"
    actor_epochs: int = 10
    gap_margin: float = 3.0
    batch_size: int = 256
    lr: float = 1e-3
    validation_fraction: float = 0.1
    max_records: int | None = None
    simulator_states: int = 2000
    simulator_horizon_s: float = 5.0
    relabel: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.actor_epochs < 0 or self.batch_size < 1:
            raise ValueError("epochs (>= 1), actor_epochs (>= 0) and batch_size (>= 1) must be valid")
        if not 0 < self.validation_fraction < 1:
            raise ValueError(f"validation_fraction: expected in (0, 1), got {self.validation_fraction}")
        if self.advantage_target not in ("hj", "zero"):
            raise ValueError(f"advantage_target: expected 'hj' or 'zero', got {self.advantage_target!r}")
        if self.safety_critic not in CRITIC_CLASSES:
            raise ValueError(
                f"safety_critic: expected one of {sorted(CRITIC_CLASSES)}, got {self.safety_critic!r}"
            )


def _vae_fingerprint(extractor: FeatureExtractor) -> str:
    digest = hashlib.sha1()
    for name, tensor in sorted(extractor.vae.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()


def encode_dataset(
    dataset: Any,
    extractor: FeatureExtractor,
    rows: np.ndarray | None = None,
    cache: Path | None = None,
    chunk: int = 4096,
    log: Callable[[str], None] = print,
) -> np.ndarray:
    """(len(rows), 33) observation vectors of the given records (all by default), from the cache
    when it was made by the same VAE from the same records."""
    rows = np.arange(len(dataset)) if rows is None else np.asarray(rows)
    digest = hashlib.sha1(rows.astype(np.int64).tobytes()).hexdigest()
    key = f"{_vae_fingerprint(extractor)}:{len(dataset)}:{digest}"
    if cache is not None and cache.exists():
        with np.load(cache, allow_pickle=False) as data:
            if str(data["key"]) == key:
                log(f"features: reusing {cache}")
                return data["obs"]
    obs = np.empty((len(rows), 33), np.float32)
    for start in range(0, len(rows), chunk):
        block = rows[start : start + chunk]
        obs[start : start + len(block)] = extractor.encode_crops(
            dataset["image"][block], dataset["speed"][block]
        )
        log(f"features: encoded {start + len(block)}/{len(rows)} frames")
    if cache is not None:
        with atomic_write(cache) as f:
            np.savez(f, obs=obs, key=np.array(key))
    return obs


def split_by_episode(episodes: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """(N,) bool, True for records of the held-out episodes (at least one episode)."""
    unique = np.unique(episodes)
    if len(unique) < 2:
        raise ValueError("dataset: needs at least 2 episodes to hold some out")
    count = min(len(unique) - 1, max(1, int(round(fraction * len(unique)))))
    return np.isin(episodes, rng.choice(unique, size=count, replace=False))


def _minimise(
    model: torch.nn.Module,
    loss_of: Callable[[torch.Tensor], torch.Tensor],
    rows: torch.Tensor,
    epochs: int,
    batch_size: int,
    lr: float,
    rng: np.random.Generator,
    name: str,
    log: Callable[[str], None],
) -> list[float]:
    """Adam on ``loss_of(minibatch of rows)``, ``epochs`` shuffled passes; the mean loss per epoch."""
    optimizer = make_adam(model.parameters(), lr)
    history = []
    for epoch in range(epochs):
        perm = rows[torch.as_tensor(rng.permutation(len(rows)))]
        total = 0.0
        for i in range(0, len(perm), batch_size):
            idx = perm[i : i + batch_size]
            loss = loss_of(idx)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += loss.item() * len(idx)
        history.append(total / len(perm))
        log(f"{name} epoch {epoch + 1}: MSE {history[-1]:.4f}")
    return history


def classification_table(
    predicted: np.ndarray,
    actual_unsafe: Callable[[float], np.ndarray] | np.ndarray,
    thresholds: Sequence[float] = THRESHOLDS,
) -> dict[str, dict[str, float]]:
    """Per threshold t: F1 / precision / recall of ``predicted <= t`` against the labels (an
    array, or a function of t such as ``lambda t: hj <= t``), and the share of positives."""
    table = {}
    for t in thresholds:
        labels = actual_unsafe(t) if callable(actual_unsafe) else np.asarray(actual_unsafe, bool)
        row = f1_scores(predicted <= t, labels)
        row["positives"] = float(np.mean(labels))
        table[f"{t:g}"] = row
    return table


@torch.no_grad()
def _batched(fn: Callable[[torch.Tensor], torch.Tensor], n: int, size: int = 8192) -> np.ndarray:
    return torch.cat([fn(torch.arange(i, min(i + size, n))) for i in range(0, n, size)]).numpy()


def hj_advantage(value: Any, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The nominal model's advantage of normalised ``actions`` at world ``states`` over one
    control period: dt (<grad V, f(x, u)> - max_u' <grad V, f(x, u')>), <= 0, zero at the HJ safe
    control. Only the u-dependent part of the kinematic car's Hamiltonian enters:
    dV/dv * a + dV/dpsi * v tan(delta) / L, with a and delta within the value's control bounds."""
    params = value.params
    gradient = value.gradient(states)
    dv, dpsi = gradient[:, 2], gradient[:, 3]
    turn = dpsi * states[:, 2] / params.wheelbase  # the coefficient of tan(delta)
    physical = vehicle.scale_action(actions)
    accel = np.clip(physical[:, 1], *params.accel_bounds)
    tan_steer = np.tan(np.clip(physical[:, 0], *params.steer_bounds))
    tan_bounds = np.tan(np.asarray(params.steer_bounds, dtype=np.float64))
    best = np.maximum(dv * params.accel_bounds[0], dv * params.accel_bounds[1])
    best = best + np.maximum(turn * tan_bounds[0], turn * tan_bounds[1])
    return (vehicle.CONTROL_PERIOD * (dv * accel + turn * tan_steer - best)).astype(np.float32)


def action_gap(
    critic: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    obs: torch.Tensor,
    safe_actions: torch.Tensor,
    rng: np.random.Generator,
) -> dict[str, float]:
    """Q_S(x, u_HJ) - Q_S(x, u) with u uniform in [-1, 1]^2, over the given records: its mean,
    5th percentile and the share below zero. The HJ safe action is the safest one, so the gap
    should never be negative; a critic that learned "the shield's actions mean danger" has it
    negative."""
    if len(obs) == 0:
        return {"records": 0, "mean": math.nan, "p05": math.nan, "negative": math.nan}
    random_actions = torch.as_tensor(rng.uniform(-1, 1, size=(len(obs), 2)).astype(np.float32))
    with torch.no_grad():
        gap = (critic(obs, safe_actions) - critic(obs, random_actions)).numpy()
    return {
        "records": len(gap),
        "mean": float(gap.mean()),
        "p05": float(np.percentile(gap, 5)),
        "negative": float(np.mean(gap < 0)),
    }


def pretrain_critic(
    dataset: Any,
    extractor: FeatureExtractor,
    output: str | Path,
    config: CriticPretrainConfig | None = None,
    value: Any = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Pretrains the safety critic (``cfg.safety_critic``: dueling or residual) and actor, writes
    them to ``output`` and the Table 3 report to ``output`` with ``.json`` and ``.md``; returns
    the report. ``value`` (the circuit's HJ value) is needed for the ``"hj"`` advantage target
    and the simulator labels."""
    cfg = config or CriticPretrainConfig()
    if cfg.advantage_target == "hj" and value is None:
        raise ValueError("advantage_target 'hj' needs the circuit's HJ value (--value)")
    if cfg.relabel and value is None:
        raise ValueError("relabel needs the HJ value to relabel the dataset with (--value)")
    output = Path(output)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    recorded = dataset["hj_value"][:].astype(np.float32)
    hj_all, safe_all = relabelled(dataset, value) if cfg.relabel else (recorded, dataset["safe_action"])
    # The records a step (an action) was taken from, with a finite value (recorded, and relabelled:
    # the same rows either way when both are finite, so the encoded features are shared); a
    # random subset of them.
    rows = np.flatnonzero(~dataset["final"][:] & np.isfinite(recorded) & np.isfinite(hj_all))
    if cfg.max_records is not None and len(rows) > cfg.max_records:
        rows = np.sort(rng.choice(rows, size=cfg.max_records, replace=False))
    obs_rows = encode_dataset(dataset, extractor, rows, output.with_suffix(".features.npz"), log=log)
    hj = hj_all[rows]
    held_out = split_by_episode(dataset["episode"][rows], cfg.validation_fraction, rng)
    train_rows, test_rows = np.flatnonzero(~held_out), np.flatnonzero(held_out)  # into ``rows``
    log(f"critic: {len(train_rows)} training records, {len(test_rows)} held out")

    obs = torch.as_tensor(obs_rows)
    actions_np = dataset["action"][rows].astype(np.float32)
    actions = torch.as_tensor(actions_np)
    safe_actions = torch.as_tensor(safe_all[rows].astype(np.float32))
    values = torch.as_tensor(hj)
    margins = torch.as_tensor(dataset["lx"][rows].astype(np.float32))  # l(x) of each record
    states = dataset["state"][rows].astype(np.float64)
    train = torch.as_tensor(train_rows)
    test = torch.as_tensor(test_rows)
    gap_rows = test[torch.as_tensor(hj[test_rows] < cfg.gap_margin)]

    def advantage_target(u: np.ndarray, picked: np.ndarray) -> torch.Tensor:
        if cfg.advantage_target == "zero":
            return torch.zeros(len(picked))
        return torch.as_tensor(hj_advantage(value, states[picked], u))

    critic = CRITIC_CLASSES[cfg.safety_critic]()
    # the action gap of Q_S = l + R is R's: l(x) cancels in Q_S(x, u_HJ) - Q_S(x, u)
    gap_at_init = action_gap(critic, obs[gap_rows], safe_actions[gap_rows], np.random.default_rng(cfg.seed))
    if isinstance(critic, ResidualQNetwork):
        critic_history = _fit_residual_critic(
            critic, obs, actions_np, values - margins, train, advantage_target, cfg, rng, log
        )
    else:
        critic_history = _fit_dueling_critic(
            critic, obs, actions_np, values, train, advantage_target, cfg, rng, log
        )
    actor = SquashedGaussianActor()
    actor_history = _minimise(
        actor,
        lambda idx: F.mse_loss(
            actor(obs[idx], deterministic=True, with_log_prob=False)[0], safe_actions[idx]
        ),
        train,
        cfg.actor_epochs,
        cfg.batch_size,
        cfg.lr,
        rng,
        "safety actor",
        log,
    )
    # the warm start this one replaces: Q_S(x, a) regressed onto V_HJ(x) with the executed action
    plain = QNetwork()
    _minimise(
        plain,
        lambda idx: F.mse_loss(plain(obs[idx], actions[idx]), values[idx]),
        train,
        cfg.epochs,
        cfg.batch_size,
        cfg.lr,
        rng,
        "executed-action critic (for comparison)",
        log,
    )

    q_test = _batched(lambda i: safety_q(critic, obs[test[i]], actions[test[i]], margins[test[i]]), len(test))
    hj_test = hj[test_rows]
    gap_rng = lambda: np.random.default_rng(cfg.seed)  # noqa: E731 - the same random actions for each critic
    report: dict[str, Any] = {
        "records": {"train": len(train_rows), "held_out": len(test_rows)},
        "advantage_target": cfg.advantage_target,
        "safety_critic": cfg.safety_critic,
        "labels": _label_source(dataset, value, cfg),
        "actor_pretrained": cfg.actor_epochs > 0,
        "critic_mse": critic_history,
        "actor_mse": actor_history,
        "held_out_mae": float(np.mean(np.abs(q_test - hj_test))),
        "table3_hj": classification_table(q_test, lambda t: hj_test <= t),
        "action_gap": {
            "margin": cfg.gap_margin,
            "initialisation": gap_at_init,
            "warm_start": action_gap(critic, obs[gap_rows], safe_actions[gap_rows], gap_rng()),
            "executed_action_regression": action_gap(plain, obs[gap_rows], safe_actions[gap_rows], gap_rng()),
        },
        "paper_table3": {
            f"{t:g}": dict(zip(("f1", "precision", "recall"), v, strict=True))
            for t, v in PAPER_TABLE3.items()
        },
    }
    if value is not None and cfg.simulator_states > 0:
        report.update(
            _simulator_report(critic, actor, extractor, dataset, rows, test_rows, value, cfg, rng, log)
        )
    save_safety_critic(
        critic,
        actor if cfg.actor_epochs > 0 else None,
        output,
        {"config": dataclasses.asdict(cfg), "report": report},
    )
    write_report(report, output)
    return report


def relabelled(dataset: Any, value: Any) -> tuple[np.ndarray, np.ndarray]:
    """(hj_value (N,), safe_action (N, 2)) of ``value`` at every record's state: its V, and the
    shield's safe action there with the dataset's creep speed (what the collector recorded)."""
    from hjspar.wrappers.shield import safe_actions

    meta = dataset.metadata
    recorded = meta.get("track_fingerprint")
    if recorded is not None and recorded != value.track.fingerprint:
        raise ValueError(
            f"relabel: the dataset was collected on track {meta.get('track')!r} (fingerprint "
            f"{recorded[:12]}), the value is of {value.track.source!r} ({value.track.fingerprint[:12]})"
        )
    states = dataset["state"][:].astype(np.float64)
    hj, safe = safe_actions(value, states, float(meta.get("creep_speed", 2.0)), creep_accel=0.3)
    return hj.astype(np.float32), safe


def _label_source(dataset: Any, value: Any, cfg: CriticPretrainConfig) -> dict[str, Any]:
    """Which value the labels are from: the dataset's (recorded at collection) or a relabelling."""
    if not cfg.relabel:
        return {"from": "dataset", "value_preset": dataset.metadata.get("value_preset")}
    params = value.params
    return {"from": "relabelled", "value_preset": params.preset, "lookup": params.lookup}


def _fit_residual_critic(
    critic: ResidualQNetwork,
    obs: torch.Tensor,
    actions: np.ndarray,
    residuals: torch.Tensor,
    train: torch.Tensor,
    advantage_target: Callable[[np.ndarray, np.ndarray], torch.Tensor],
    cfg: CriticPretrainConfig,
    rng: np.random.Generator,
    log: Callable[[str], None],
) -> list[float]:
    """R(x, u) onto V_HJ(x) - l(x) + A(x, u) at the record's action and at a fresh uniform action:
    Q_S = l + R then fits the dueling critic's targets, and the dataset's actions are no label."""

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        picked = idx.numpy()
        random_actions = rng.uniform(-1, 1, size=(len(idx), 2)).astype(np.float32)
        executed = critic(obs[idx], torch.as_tensor(actions[picked]))
        random = critic(obs[idx], torch.as_tensor(random_actions))
        return F.mse_loss(executed, residuals[idx] + advantage_target(actions[picked], picked)) + F.mse_loss(
            random, residuals[idx] + advantage_target(random_actions, picked)
        )

    return _minimise(critic, loss_of, train, cfg.epochs, cfg.batch_size, cfg.lr, rng, "critic", log)


def _fit_dueling_critic(
    critic: DuelingQNetwork,
    obs: torch.Tensor,
    actions: np.ndarray,
    values: torch.Tensor,
    train: torch.Tensor,
    advantage_target: Callable[[np.ndarray, np.ndarray], torch.Tensor],
    cfg: CriticPretrainConfig,
    rng: np.random.Generator,
    log: Callable[[str], None],
) -> list[float]:
    """V_S(x) onto V_HJ(x), and A_S(x, u) onto its target at the record's action and at a fresh
    uniform action (so the dataset's actions are not the only ones the head sees)."""

    def loss_of(idx: torch.Tensor) -> torch.Tensor:
        picked = idx.numpy()
        random_actions = rng.uniform(-1, 1, size=(len(idx), 2)).astype(np.float32)
        value, advantage = critic.value_and_advantage(obs[idx], torch.as_tensor(actions[picked]))
        random_advantage = critic.advantage(obs[idx], torch.as_tensor(random_actions))
        return (
            F.mse_loss(value, values[idx])
            + F.mse_loss(advantage, advantage_target(actions[picked], picked))
            + F.mse_loss(random_advantage, advantage_target(random_actions, picked))
        )

    return _minimise(critic, loss_of, train, cfg.epochs, cfg.batch_size, cfg.lr, rng, "critic", log)


def _simulator_report(
    critic: SafetyCritic,
    actor: SquashedGaussianActor,
    extractor: FeatureExtractor,
    dataset: Any,
    rows: np.ndarray,
    test_rows: np.ndarray,
    value: Any,
    cfg: CriticPretrainConfig,
    rng: np.random.Generator,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """Scores against the true car at held-out states pushed off the dataset's (safe)
    distribution, each rendered afresh by the env's camera at its new pose."""
    from hjspar.envs.racing_env import RacingEnv
    from hjspar.pretrain.simulator_labels import perturb_states, render_crops, simulator_labels

    picked = np.sort(rng.choice(test_rows, size=min(cfg.simulator_states, len(test_rows)), replace=False))
    states = perturb_states(dataset["state"][rows[picked]], rng)
    log(f"simulator labels: rolling out the HJ safe controller from {len(states)} perturbed held-out states")
    fails = simulator_labels(states, value, cfg.simulator_horizon_s)
    env = RacingEnv(track=dataset.metadata.get("track", "thruxton"))
    x = torch.as_tensor(extractor.encode_crops(render_crops(env, states), states[:, 2]))
    env.close()
    l = torch.as_tensor(value.track.signed_distance(states[:, :2]), dtype=torch.float32)  # the env's lx
    with torch.no_grad():
        v_critic = safety_q(critic, x, actor(x, deterministic=True, with_log_prob=False)[0], l).numpy()
    hj = np.nan_to_num(value.interpolate(states), nan=-1.0)
    return {
        "simulator": {
            "states": len(states),
            "failures": int(fails.sum()),
            "horizon_s": cfg.simulator_horizon_s,
            "perturbation": "speed + U(0, 20) m/s, heading + N(0, 0.25) rad, lateral + N(0, 2) m",
            "critic": classification_table(v_critic, fails),
            "hj_value": classification_table(hj, fails),
        }
    }


def _markdown_table(table: dict[str, dict[str, float]], title: str) -> list[str]:
    lines = [f"| {title} | F1 | precision | recall | positives |", "|---|---|---|---|---|"]
    for t, row in table.items():
        lines.append(
            f"| V_S <= {t} | {row['f1']:.2f} | {row['precision']:.2f} | {row['recall']:.2f} | "
            f"{_percent(row.get('positives'))} |"
        )
    return lines


def _percent(share: float | None) -> str:
    """A share as a percentage; n/a where none is known (the paper reports no share of positives)."""
    return "n/a" if share is None else f"{100 * share:.1f}%"


def write_report(report: dict[str, Any], output: Path) -> None:
    """``OUTPUT.json`` (everything) and ``OUTPUT.md`` (the Table 3 tables)."""
    with atomic_write(output.with_suffix(".json"), "w") as f:
        json.dump(report, f, indent=2)
    lines = ["# Pretrained safety critic (Table 3)", ""]
    lines += [
        f"Safety critic: {report.get('safety_critic', 'dueling')}. "
        f"Held-out records: {report['records']['held_out']}; MAE against the HJ value "
        f"{report['held_out_mae']:.3f} m.",
        "",
    ]
    lines += _markdown_table(report["table3_hj"], "Q_S(x, a) vs HJ value") + [""]
    gap = report["action_gap"]
    lines += [
        f"Action gap Q_S(x, u_HJ) - Q_S(x, u_random) on held-out records with V_HJ < {gap['margin']:g} "
        f"(advantage target {report['advantage_target']!r}; never negative for a critic that knows "
        "the HJ action is the safest):",
        "",
        "| critic | records | mean (m) | 5th percentile (m) | negative |",
        "|---|---|---|---|---|",
    ]
    for name in ("initialisation", "warm_start", "executed_action_regression"):
        row = gap[name]
        lines.append(
            f"| {name.replace('_', ' ')} | {row['records']} | {row['mean']:.3f} | {row['p05']:.3f} | "
            f"{100 * row['negative']:.1f}% |"
        )
    lines.append("")
    lines += _markdown_table(report["paper_table3"], "paper (Table 3)") + [""]
    if "simulator" in report:
        sim = report["simulator"]
        lines += [
            f"Simulator labels: {sim['failures']} of {sim['states']} perturbed held-out states "
            f"({sim['perturbation']}) lose the car under the HJ safe controller on the true dynamics "
            f"within {sim['horizon_s']:g} s.",
            "",
        ]
        lines += _markdown_table(sim["critic"], "V_S(x) = Q_S(x, pi_S(x)) vs simulator") + [""]
        lines += _markdown_table(sim["hj_value"], "HJ value vs simulator") + [""]
    with atomic_write(output.with_suffix(".md"), "w") as f:
        f.write("\n".join(lines))
