"""Neural networks of SPAR (the paper's Table 2): the VAE visual encoder, the speed encoder, the
actors and critics, and the frozen-VAE feature extractor the agents and the replay buffer use."""

from hjspar.nn.features import FeatureExtractor, select_device
from hjspar.nn.networks import (
    ACTION_DIM,
    FEATURE_DIM,
    OBSERVATION_DIM,
    SPEED_SCALE,
    DeterministicActor,
    DuelingQNetwork,
    QEnsemble,
    QNetwork,
    ResidualQNetwork,
    SpeedEncoder,
    SquashedGaussianActor,
)
from hjspar.nn.vae import CROP_HEIGHT, CROP_WIDTH, LATENT_DIM, VAE, vae_loss

__all__ = [
    "ACTION_DIM",
    "CROP_HEIGHT",
    "CROP_WIDTH",
    "FEATURE_DIM",
    "LATENT_DIM",
    "OBSERVATION_DIM",
    "SPEED_SCALE",
    "VAE",
    "DeterministicActor",
    "DuelingQNetwork",
    "FeatureExtractor",
    "QEnsemble",
    "QNetwork",
    "ResidualQNetwork",
    "SpeedEncoder",
    "SquashedGaussianActor",
    "select_device",
    "vae_loss",
]
