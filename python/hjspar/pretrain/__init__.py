"""Pretraining on a SafeRandom transition dataset (``hjspar-collect``): the VAE visual encoder,
then the safety critic (and safety actor) on the nominal model's HJ value, with the paper's
Table 3 report."""

from hjspar.pretrain.critic import CriticPretrainConfig, encode_dataset, pretrain_critic
from hjspar.pretrain.simulator_labels import simulator_labels
from hjspar.pretrain.vae import VAEPretrainConfig, pretrain_vae, reconstruction_figure

__all__ = [
    "CriticPretrainConfig",
    "VAEPretrainConfig",
    "encode_dataset",
    "pretrain_critic",
    "pretrain_vae",
    "reconstruction_figure",
    "simulator_labels",
]
