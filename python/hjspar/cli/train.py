"""``hjspar-train``: train SAC, SafeSAC, SPAR or SAC-Lagrangian on a circuit.

    hjspar-train --agent sac|safesac|spar|saclag [--track PATH] [--value OUT] [--vae vae.pt]
                 [--critic critic.pt] [--steps N] [--seed S] -o RUNDIR [--resume]

RUNDIR gets ``config.json``, ``eval.csv`` (one deterministic lap from the start line every
``--eval-interval`` steps: ECP, AATS, interventions/km, violations/km and the other L2R metrics),
``episodes.csv``, TensorBoard logs (``charts/``, ``losses/``, ``safety/``) and ``checkpoint/``.
Ctrl-C saves a checkpoint and exits; ``--resume`` continues exactly where it stopped (with the
run's saved configuration).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from hjspar._atomic import check_writable_dir
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.training.config import AGENTS, PRESETS, TrainConfig, preset, read_run_config


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hjspar-train", description=__doc__.split("\n\n")[0])
    p.add_argument("--agent", choices=AGENTS, help="the agent (its paper preset)")
    p.add_argument("--preset", choices=sorted(PRESETS), help="a named preset instead of --agent's")
    p.add_argument("-o", "--output", type=Path, required=True, help="run directory")
    p.add_argument("--resume", action="store_true", help="continue the run in RUNDIR from its checkpoint")
    p.add_argument("--track", help="bundled track name or TUM CSV (default: thruxton)")
    p.add_argument("--value", help="HJ value file (SafeSAC's shield; logged for SAC and SPAR)")
    p.add_argument("--vae", help="pretrained VAE (hjspar-pretrain vae)")
    p.add_argument("--critic", help="pretrained safety critic (hjspar-pretrain critic), SPAR's warm start")
    p.add_argument("--steps", type=int, help="environment steps (default 250000)")
    p.add_argument("--seed", type=int)
    p.add_argument("--margin", type=float, help="safety margin eps (SafeSAC 4.2, SPAR 3.0)")
    p.add_argument(
        "--cost-limit", type=float, help="SAC-Lagrangian: the cost budget per 1,000 steps (default 25)"
    )
    p.add_argument("--no-warm-start", action="store_true", help="SPAR: train the safety critic from scratch")
    p.add_argument(
        "--intervention-test",
        choices=("safety_action", "performance_action"),
        help="SPAR: Q_S(x, pi_S(x)) <= eps (default) or Algorithm 1's Q_S(x, u) < eps",
    )
    p.add_argument(
        "--safety-actor",
        choices=("squashed_gaussian", "deterministic"),
        help="SPAR: the release's squashed-Gaussian pi_S (default) or Algorithm 1's deterministic one",
    )
    p.add_argument(
        "--safety-critic",
        choices=("dueling", "residual"),
        help="SPAR: the release's dueling Q_S = V_S + A_S (default) or its later residual "
        "Q_S = l(x) + R(x, u) (--critic from hjspar-pretrain critic --safety-critic residual)",
    )
    p.add_argument(
        "--safety-alpha",
        type=float,
        help="SPAR: the squashed-Gaussian pi_S's fixed entropy weight (default 0.2, the release's)",
    )
    p.add_argument(
        "--safety-action-rule",
        choices=("policy", "critic_argmax"),
        help="SPAR: the safety action is pi_S's (default, the release's) or the argmax of the learned "
        "Q_S over a 9 x 9 grid of the action square (hjspar's variant)",
    )
    p.add_argument(
        "--target-rule",
        choices=("policy", "max"),
        help="SPAR: the safety target's next value at u' from pi_S (default, the release's) or "
        "Eq. 6's max over a 3 x 3 grid of the action square (hjspar's variant)",
    )
    p.add_argument(
        "--hj-fallback",
        type=float,
        metavar="EPS",
        help="SPAR variant: the HJ safe control where V_S lets the action pass but V_HJ < EPS (m)",
    )
    p.add_argument(
        "--hj-shield",
        type=float,
        metavar="EPS",
        help="SPAR variant: the HJ safe control wherever V_HJ < EPS (m), before SPAR's own test",
    )
    p.add_argument(
        "--hj-handover",
        type=int,
        metavar="STEPS",
        help="SPAR variant: the HJ shield (eps: --hj-fallback's or --hj-shield's, else --margin) "
        "decides until STEPS",
    )
    p.add_argument(
        "--rescue-batch",
        type=int,
        metavar="N",
        help="SPAR variant: pi_S's loss also averages over N states where a safety action was applied",
    )
    p.add_argument(
        "--gamma-schedule",
        choices=("paper", "run_length", "fixed"),
        help="SPAR: the safety discount's 250k-step schedule (default), compressed into --steps, or fixed",
    )
    p.add_argument(
        "--penalty-per",
        choices=("event", "step"),
        help="the intervention penalty once per intervention (default, the release) or per intervened step",
    )
    p.add_argument(
        "--store-interventions",
        action=argparse.BooleanOptionalAction,
        help="store the safety policy's transitions (default: yes for SPAR, no for SafeSAC, the release)",
    )
    p.add_argument(
        "--random-steps", type=int, help="uniform random actions first (default: SPAR 5000, else 2000)"
    )
    p.add_argument("--eval-interval", type=int)
    p.add_argument("--eval-max-steps", type=int, help="step limit of an evaluation lap (default 50000)")
    p.add_argument("--checkpoint-interval", type=int)
    p.add_argument("--warmup-steps", type=int, help="updates start at this step (default 2000)")
    p.add_argument("--dynamics", choices=("dynamic", "kinematic"))
    p.add_argument("--device", help="auto (CUDA if present), cpu, cuda, ...")
    p.add_argument("--threads", type=int, dest="torch_threads", help="torch intra-op threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar / status lines")
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    name = args.preset or args.agent
    if name is None:
        raise ValueError("--agent (or --preset) is required for a new run")
    if args.agent is not None and args.preset is not None and PRESETS[args.preset]["agent"] != args.agent:
        raise ValueError(f"--preset {args.preset} is not an agent {args.agent!r} preset")
    if name == "spar" and args.no_warm_start:
        name = "spar_cold"
    fields: dict[str, Any] = {}
    for key in (
        "track",
        "value",
        "vae",
        "critic",
        "steps",
        "seed",
        "eval_interval",
        "eval_max_steps",
        "checkpoint_interval",
        "warmup_steps",
        "random_steps",
        "penalty_per",
        "store_interventions",
        "dynamics",
        "device",
        "torch_threads",
    ):
        if getattr(args, key) is not None:
            fields[key] = getattr(args, key)
    config = preset(name, **fields)
    if args.margin is not None:
        if config.agent == "spar":
            config.spar = dataclasses.replace(config.spar, margin=args.margin)
        else:
            config.margin = args.margin
    if args.cost_limit is not None:
        if config.agent != "saclag":
            raise ValueError(
                "--cost-limit: only SAC-Lagrangian (--agent saclag, --preset saclag_binding) has a cost limit"
            )
        config.saclag = dataclasses.replace(config.saclag, cost_limit=args.cost_limit)
    spar_keys = (
        "intervention_test",
        "safety_actor",
        "safety_critic",
        "gamma_schedule",
        "safety_alpha",
        "safety_action_rule",
        "target_rule",
    )
    for key in spar_keys:
        if getattr(args, key) is not None:
            config.spar = dataclasses.replace(config.spar, **{key: getattr(args, key)})
    if args.hj_fallback is not None and args.hj_shield is not None and args.hj_fallback != args.hj_shield:
        raise ValueError(
            f"--hj-fallback {args.hj_fallback:g} and --hj-shield {args.hj_shield:g}: "
            "the variants share one eps on V_HJ; give the same value"
        )
    if args.hj_fallback is not None:
        config.spar = dataclasses.replace(config.spar, hj_fallback=True, hj_margin=args.hj_fallback)
    if args.hj_shield is not None:
        config.spar = dataclasses.replace(config.spar, hj_shield=True, hj_margin=args.hj_shield)
    if args.hj_handover is not None:
        config.spar = dataclasses.replace(config.spar, hj_handover_steps=args.hj_handover)
    if args.rescue_batch is not None:
        config.spar = dataclasses.replace(config.spar, rescue_batch=args.rescue_batch)
    return config


def _saved_config(rundir: Path) -> TrainConfig:
    """The configuration a run saved (``--resume``), or a ValueError naming its file."""
    path = rundir / "config.json"
    if not path.exists():
        raise ValueError(f"{rundir}: no run to resume (expected {path})")
    return read_run_config(path)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from hjspar.training.trainer import Trainer

        if args.resume:
            config = _saved_config(args.output)
        else:
            check_writable_dir(args.output)
            config = config_from_args(args)
        trainer = Trainer(config, args.output, resume=args.resume, progress=not args.no_progress)
        try:
            status = trainer.run()
        finally:
            trainer.close()
    except USAGE_ERRORS as err:
        return report_error("hjspar-train", err)
    except KeyboardInterrupt:  # before the loop took over Ctrl-C (setup, resume replay)
        print("hjspar-train: interrupted before training started; nothing was changed", file=sys.stderr)
        return 130
    if status == "interrupted":
        print(
            f"hjspar-train: interrupted at step {trainer.step}; checkpoint saved, continue with --resume",
            file=sys.stderr,
        )
        return 130
    print(f"hjspar-train: {trainer.step} steps done; results in {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
