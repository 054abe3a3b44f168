"""``hjspar-pretrain vae|critic``: SPAR's pretrained VAE encoder and warm-start safety critic.

    hjspar-pretrain vae --data DATASET_DIR -o vae.pt
    hjspar-pretrain critic --data DATASET_DIR --vae vae.pt -o critic.pt [--value OUT.hjv [--relabel]]
                           [--safety-critic dueling|residual]

The dataset is a SafeRandom collection (``hjspar-collect``). ``vae`` also writes ``vae.png``
(held-out frames and reconstructions); ``critic`` writes ``critic.json`` / ``critic.md`` (Table 3,
and with ``--value`` the same scores against simulator labels) and caches the encoded dataset in
``critic.features.npz``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from hjspar._atomic import check_writable_file
from hjspar.cli._common import USAGE_ERRORS, report_error
from hjspar.nn.features import FeatureExtractor, select_device


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hjspar-pretrain", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)

    vae = sub.add_parser("vae", help="train the VAE visual encoder on dataset frames")
    vae.add_argument("--data", type=Path, required=True, help="dataset directory (hjspar-collect)")
    vae.add_argument("-o", "--output", type=Path, required=True, help="VAE weights file (.pt)")
    vae.add_argument("--frames", type=int, default=20_000, help="frames to train on (default 20000)")
    vae.add_argument("--epochs", type=int, default=10)
    vae.add_argument("--batch-size", type=int, default=64)
    vae.add_argument("--lr", type=float, default=1e-3)
    vae.add_argument("--kl-weight", type=float, default=1.0)
    vae.add_argument(
        "--time-limit",
        type=float,
        help="minutes of training at most (default: none; all --epochs, deterministic for a seed)",
    )

    critic = sub.add_parser("critic", help="regress the safety critic onto the dataset's HJ value")
    critic.add_argument("--data", type=Path, required=True, help="dataset directory (hjspar-collect)")
    critic.add_argument("--vae", type=Path, required=True, help="pretrained VAE (hjspar-pretrain vae)")
    critic.add_argument("-o", "--output", type=Path, required=True, help="safety critic file (.pt)")
    critic.add_argument(
        "--value",
        type=Path,
        help="the circuit's HJ value (needed by --advantage-target hj; also scores against simulator labels)",
    )
    critic.add_argument("--epochs", type=int, default=10)
    critic.add_argument(
        "--actor-epochs", type=int, default=10, help="safety actor warm start (0: none, as the release)"
    )
    critic.add_argument(
        "--advantage-target",
        choices=("hj", "zero"),
        default="hj",
        help="A_S's warm-start target: the nominal model's advantage (needs --value) or zero",
    )
    critic.add_argument(
        "--safety-critic",
        choices=("dueling", "residual"),
        default="dueling",
        help="the critic to warm-start: dueling V_S + A_S (preset spar) or residual l(x) + R(x, u), "
        "R regressed onto V_HJ - l (preset spar_residual)",
    )
    critic.add_argument("--simulator-states", type=int, default=2000, help="0: no simulator labels")
    critic.add_argument("--records", type=int, help="a random subset of this many records (default: all)")
    critic.add_argument(
        "--relabel",
        action="store_true",
        help="take the HJ labels (value, safe action) from --value at the records' states instead of "
        "those recorded in the dataset (warm-start from another value, e.g. --preset paper's)",
    )

    for sp in (vae, critic):
        sp.add_argument("--seed", type=int, default=0)
        sp.add_argument("--device", default="auto", help="auto (CUDA if present), cpu, cuda, ...")
        sp.add_argument("--threads", type=int, help="torch intra-op threads")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from hjspar.data import open_dataset

        check_writable_file(args.output)
        if args.threads is not None:
            if args.threads < 1:
                raise ValueError("--threads: expected >= 1")
            torch.set_num_threads(args.threads)
        device = select_device(args.device)
        dataset = open_dataset(args.data)
        if args.what == "vae":
            from hjspar.pretrain.vae import VAEPretrainConfig, pretrain_vae

            config = VAEPretrainConfig(
                frames=args.frames,
                epochs=args.epochs,
                batch_size=args.batch_size,
                lr=args.lr,
                kl_weight=args.kl_weight,
                time_limit_s=None if args.time_limit is None else 60.0 * args.time_limit,
                seed=args.seed,
            )
            pretrain_vae(dataset, args.output, config, device)
            print(f"wrote {args.output} and {args.output.with_suffix('.png')}")
        else:
            from hjspar.pretrain.critic import CriticPretrainConfig, pretrain_critic
            from hjspar.track_value import load_track_value

            value = load_track_value(args.value) if args.value is not None else None
            config = CriticPretrainConfig(
                epochs=args.epochs,
                actor_epochs=args.actor_epochs,
                advantage_target=args.advantage_target,
                safety_critic=args.safety_critic,
                simulator_states=args.simulator_states,
                max_records=args.records,
                relabel=args.relabel,
                seed=args.seed,
            )
            pretrain_critic(dataset, FeatureExtractor.from_file(args.vae, device), args.output, config, value)
            print(args.output.with_suffix(".md").read_text())
            print(
                f"wrote {args.output}, {args.output.with_suffix('.json')}, {args.output.with_suffix('.md')}"
            )
    except USAGE_ERRORS as err:
        return report_error("hjspar-pretrain", err)
    except KeyboardInterrupt:
        print("hjspar-pretrain: interrupted (the VAE keeps its last finished epoch)", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
