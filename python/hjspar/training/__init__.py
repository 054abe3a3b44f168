"""Training SAC, SafeSAC and SPAR: configurations with the paper's presets, the replay buffer of
frozen-VAE features, the loop with evaluation, logs and exact checkpoints."""

from hjspar.training.config import AGENTS, PRESETS, PenaltyConfig, TrainConfig, preset
from hjspar.training.replay import ReplayBuffer
from hjspar.training.trainer import Trainer, f1_scores, make_env

__all__ = [
    "AGENTS",
    "PRESETS",
    "PenaltyConfig",
    "ReplayBuffer",
    "TrainConfig",
    "Trainer",
    "f1_scores",
    "make_env",
    "preset",
]
