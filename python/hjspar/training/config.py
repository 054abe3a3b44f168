"""Training configurations: one dataclass per run, with presets for the paper's agents.

``TrainConfig`` holds what every agent shares (env, budget, logging, checkpoints); its ``sac`` /
``spar`` / ``saclag`` fields hold the learners' hyperparameters (SPAR's and SAC-Lagrangian's SAC
settings are the ``sac`` field's). ``preset(name)`` gives the paper's settings:

- ``sac``: SAC on the frozen-VAE features, no safety layer.
- ``safesac``: SAC inside the static HJ shield (eps 4.2), SafeSAC's penalty once per intervention;
  the shield's transitions are not stored (the release).
- ``safesac_stored``: SafeSAC storing the shield's transitions in its replay buffer, as SPAR
  stores its safety policy's (hjspar's ablation of the release's rule: it stops a SafeSAC seed
  from collapsing into the shield driving every step, ``results/table1_robust/``).
- ``spar``: Algorithm 1 as released, with the warm-started safety critic (eps 3.0), SPAR's
  penalty once per intervention, the safety policy's transitions stored, 5,000 random steps.
- ``spar_cold``: SPAR without the warm start (the paper's Sec. 5.1 ablation).
- ``spar_algorithm1``: SPAR testing the performance action, Q_S(x, u) < eps, as Algorithm 1 prints.
- ``spar_critic_warm_start``: SPAR warm-starting the critic only, pi_S from scratch (the release's
  warm start; ``spar`` also starts pi_S from the pretrained file's safety actor, hjspar's addition).
- ``spar_deterministic``: SPAR with Algorithm 1's deterministic pi_S and its target actor.
- ``spar_hj_fallback``, ``spar_hj_shield``, ``spar_hj_handover``: hjspar's variants consulting
  the static HJ value (``hjspar.agents.spar``).
- ``spar_hj_rescues``: the handover with pi_S trained on the HJ shield's rescues before it acts.
- ``spar_low_entropy``, ``spar_hj_rescues_low_entropy``: ``spar`` and ``spar_hj_rescues`` with
  pi_S's entropy weight 0.01 instead of the release's 0.2, small against the range of A_S.
- ``spar_critic_argmax``, ``spar_hj_rescues_critic_argmax``: ``spar`` and ``spar_hj_rescues``
  whose safety action is the learned critic's best on a 9 x 9 action grid, argmax_u Q_S(x, u),
  instead of pi_S's mean (pi_S still trains and samples the target's u').
- ``spar_max_target``, ``spar_hj_rescues_max_target``: the critic-argmax presets whose safety
  target is Eq. 6's max_u' Q'_S(x', u') over a 3 x 3 action grid instead of Q'_S at u' ~ pi_S:
  the test, the rescue and the target all read the critic's best action (Q-learning of the
  safety value, as the paper's Appendix A learns it).
- ``spar_residual``: SPAR with the release's later residual safety critic, Q_S = l(x) + R(x, u)
  (its warm start: ``hjspar-pretrain critic --safety-critic residual``).
- ``saclag``: SAC-Lagrangian (``hjspar.agents.saclag``), the CMDP baseline: a cost critic on the
  env's per-step cost and a multiplier keeping it under 25 per 1,000 steps; no shield, no penalty.
- ``saclag_binding``: SAC-Lagrangian with a budget that binds on Thruxton (2.5 per 1,000 steps)
  and its cost target clipped to the range of a discounted cost sum.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from hjspar.agents.sac import SACConfig
from hjspar.agents.saclag import SACLagConfig
from hjspar.agents.spar import SPARConfig

AgentName = Literal["sac", "safesac", "spar", "saclag"]
AGENTS = ("sac", "safesac", "spar", "saclag")

__all__ = ["AGENTS", "PRESETS", "PenaltyConfig", "TrainConfig", "preset", "read_run_config"]


@dataclasses.dataclass
class PenaltyConfig:
    """The reward written over the transition just before an intervention (once per intervention,
    the release: ``TrainConfig.penalty_per``): ``-min(high, max(low, gain * max(v - offset, 0)))``
    with v the speed (m/s) where the safety policy takes over."""

    gain: float = 3.0
    offset: float = 5.0
    low: float = 3.0
    high: float = 15.0

    def __call__(self, speed: float) -> float:
        return -min(self.high, max(self.low, self.gain * max(speed - self.offset, 0.0)))


SPAR_PENALTY = PenaltyConfig(gain=3.0, offset=5.0, low=3.0, high=15.0)
SAFESAC_PENALTY = PenaltyConfig(gain=3.0, offset=3.0, low=3.0, high=25.0)


@dataclasses.dataclass
class TrainConfig:
    """One training run.

    Attributes:
        agent: ``"sac"``, ``"safesac"``, ``"spar"`` or ``"saclag"``.
        track: bundled track name or TUM CSV path.
        value: HJ value file: the shield of SafeSAC (required there); for SAC and SPAR only logged
            (the HJ value along the run; the learned critic's F1 against it).
        vae: pretrained VAE (``hjspar-pretrain vae``); None: a randomly initialised frozen encoder
            (random convolutional features; for tests, not for results).
        critic: pretrained safety critic (``hjspar-pretrain critic``), SPAR's warm start.
        warm_start: require ``critic`` for SPAR (False: train the safety critic from scratch).
        steps: environment steps in total.
        seed: seeds torch, numpy and the env.
        warmup_steps: updates start at this step (then one update per step; the release: 2,000).
        random_steps: uniform random actions for this many steps, without the learner's own
            safety layer (SPAR's); None: the release's, 5,000 for SPAR and 2,000 for SAC and
            SafeSAC (SafeSAC's shield is in the env and stays on).
        buffer_size: replay capacity (transitions).
        margin: the shield's eps for SafeSAC (SPAR's eps is ``spar.margin``).
        penalty: reward of the transition before an intervention (None: keep the env's reward).
        penalty_per: ``"event"``: once per intervention, on the transition into its first step
            (the release); ``"step"``: on the transition before every intervened step.
        store_interventions: whether transitions the safety policy chose go into the replay
            buffer; None: the release's choice, yes for SPAR, no for SafeSAC.
        dynamics: the simulator's car (``"dynamic"``, the true dynamics, or ``"kinematic"``).
        camera_width, camera_height: the env's camera (SPAR: 192 x 144; the crop needs that size).
        max_episode_steps: training episodes truncate here (the paper: 50,000).
        eval_interval: env steps between evaluations (1 lap, start line, deterministic policy).
        eval_max_steps: step limit of an evaluation episode.
        final_laps: deterministic laps at the end of the run from distinct start points, at arc
            lengths k L / (final_laps + 1), k = 1..final_laps (``final_laps.csv``): the policy
            away from the one start line every evaluation uses. 0: none.
        checkpoint_interval: env steps between checkpoints (one is also written at the end).
        log_interval: env steps between TensorBoard / console summaries.
        device: ``"auto"`` (CUDA if present), ``"cpu"``, ``"cuda"``, ...
        torch_threads: intra-op threads on the CPU (1 is fastest for these small networks).
        overlap_env_step: step the simulator and encode its frame in a worker process while the
            update runs, so a second core hides their cost (``hjspar.training.env_worker``). The
            update's minibatch is then drawn before the step's own transition is stored (a
            one-transition lag; SAC's updates are otherwise unchanged, and runs stay
            deterministic and resumable).
    """

    agent: AgentName = "spar"
    track: str = "thruxton"
    value: str | None = None
    vae: str | None = None
    critic: str | None = None
    warm_start: bool = True
    steps: int = 250_000
    seed: int = 0
    warmup_steps: int = 2_000
    random_steps: int | None = None
    buffer_size: int = 250_000
    margin: float = 4.2
    penalty: PenaltyConfig | None = None
    penalty_per: Literal["event", "step"] = "event"
    store_interventions: bool | None = None
    dynamics: Literal["dynamic", "kinematic"] = "dynamic"
    camera_width: int = 192
    camera_height: int = 144
    max_episode_steps: int = 50_000
    eval_interval: int = 5_000
    eval_max_steps: int = 50_000
    final_laps: int = 3
    checkpoint_interval: int = 10_000
    log_interval: int = 1_000
    device: str = "auto"
    torch_threads: int = 1
    overlap_env_step: bool = True
    sac: SACConfig = dataclasses.field(default_factory=SACConfig)
    spar: SPARConfig = dataclasses.field(default_factory=SPARConfig)
    saclag: SACLagConfig = dataclasses.field(default_factory=SACLagConfig)

    def __post_init__(self) -> None:
        if isinstance(self.sac, Mapping):
            self.sac = SACConfig(**self.sac)
        if isinstance(self.spar, Mapping):
            self.spar = SPARConfig(**self.spar)
        if isinstance(self.saclag, Mapping):
            self.saclag = SACLagConfig(**self.saclag)
        if isinstance(self.penalty, Mapping):
            self.penalty = PenaltyConfig(**self.penalty)
        if self.agent not in AGENTS:
            raise ValueError(f"agent: expected one of {AGENTS}, got {self.agent!r}")
        for name in (
            "steps",
            "buffer_size",
            "eval_interval",
            "eval_max_steps",
            "checkpoint_interval",
            "log_interval",
            "max_episode_steps",
            "torch_threads",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.random_steps is None:
            self.random_steps = 5_000 if self.agent == "spar" else 2_000
        if self.store_interventions is None:
            self.store_interventions = self.agent == "spar"
        for name in ("warmup_steps", "random_steps", "final_laps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        if self.penalty_per not in ("event", "step"):
            raise ValueError(f"penalty_per: expected 'event' or 'step', got {self.penalty_per!r}")
        if not math.isfinite(self.margin):
            raise ValueError(f"margin: expected a finite number, got {self.margin}")
        if self.agent == "safesac" and self.value is None:
            raise ValueError("value: SafeSAC needs the HJ value file of its shield (--value)")
        if self.agent == "spar" and self.spar.uses_hj_value and self.value is None:
            raise ValueError(
                "value: SPAR's HJ fallback, shield and handover need the track's HJ value file (--value)"
            )
        if self.agent == "spar" and self.warm_start and self.critic is None:
            raise ValueError(
                "critic: SPAR warm-starts from a pretrained safety critic (--critic, from "
                "hjspar-pretrain critic); --no-warm-start (preset spar_cold) trains it from scratch"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        return cls(**dict(data))


def read_run_config(path: str | os.PathLike[str]) -> TrainConfig:
    """The configuration a run saved (its ``config.json``), or a ValueError naming the file."""
    try:
        return TrainConfig.from_dict(json.loads(Path(path).read_text()))
    except (OSError, ValueError, TypeError, KeyError, AttributeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a valid run configuration ({err})") from err


# pi_S's entropy weight fitted to Q_S's scale: A_S spans 0.06-0.43 m over the action square in the
# 250k runs, so the release's 0.2 leaves pi_S near uniform (results/paper_scale_paper/README.md)
LOW_SAFETY_ALPHA = 0.01

PRESETS: dict[str, dict[str, Any]] = {
    "sac": {"agent": "sac", "penalty": None},
    "safesac": {"agent": "safesac", "margin": 4.2, "penalty": SAFESAC_PENALTY},
    "safesac_stored": {
        "agent": "safesac",
        "margin": 4.2,
        "penalty": SAFESAC_PENALTY,
        "store_interventions": True,
    },
    "spar": {"agent": "spar", "penalty": SPAR_PENALTY},
    "spar_cold": {"agent": "spar", "penalty": SPAR_PENALTY, "warm_start": False},
    "spar_algorithm1": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(intervention_test="performance_action"),
    },
    "spar_critic_warm_start": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(pretrained_actor=False),
    },
    "spar_deterministic": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(safety_actor="deterministic"),
    },
    "spar_hj_fallback": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(hj_fallback=True),
    },
    "spar_hj_shield": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(hj_shield=True),
    },
    "spar_hj_handover": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(hj_handover_steps=25_000),
    },
    "spar_hj_rescues": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(hj_handover_steps=25_000, rescue_batch=256),
    },
    "spar_low_entropy": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(safety_alpha=LOW_SAFETY_ALPHA),
    },
    "spar_hj_rescues_low_entropy": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(hj_handover_steps=25_000, rescue_batch=256, safety_alpha=LOW_SAFETY_ALPHA),
    },
    "spar_critic_argmax": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(safety_action_rule="critic_argmax"),
    },
    "spar_hj_rescues_critic_argmax": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(hj_handover_steps=25_000, rescue_batch=256, safety_action_rule="critic_argmax"),
    },
    "spar_max_target": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(safety_action_rule="critic_argmax", target_rule="max"),
    },
    "spar_hj_rescues_max_target": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(
            hj_handover_steps=25_000, rescue_batch=256, safety_action_rule="critic_argmax", target_rule="max"
        ),
    },
    "spar_residual": {
        "agent": "spar",
        "penalty": SPAR_PENALTY,
        "spar": SPARConfig(safety_critic="residual"),
    },
    "saclag": {"agent": "saclag", "penalty": None},
    "saclag_binding": {
        "agent": "saclag",
        "penalty": None,
        "saclag": SACLagConfig(cost_limit=2.5, bounded_cost_target=True),
    },
}


def preset(name: str, **overrides: Any) -> TrainConfig:
    """The named preset with ``overrides`` applied (any TrainConfig field)."""
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {name!r}")
    fields = {
        k: (dataclasses.replace(v) if dataclasses.is_dataclass(v) else v) for k, v in PRESETS[name].items()
    }
    fields.update(overrides)
    return TrainConfig(**fields)
