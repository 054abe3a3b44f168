"""The VAE visual encoder and decoder of SPAR's Table 2, made to close.

Input: SPAR's camera crop, (N, 3, 42, 144) floats in [0, 1] (``hjspar.data.spar_crop`` / 255).
Encoder: four 4x4 stride-2 padding-1 convolutions 3 -> 32 -> 64 -> 128 -> 256 with ReLU, giving
(256, 2, 9) = 4608 values, then two linear heads to the 32-d mean and log-variance.

Deviations from Table 2 as printed, each needed for the network to exist:

1. The decoder starts with a linear layer 32 -> 4608 and an unflatten to (256, 2, 9): the table
   feeds ``encoder.conv4`` to the decoder, which would skip the bottleneck (no generative model,
   nothing for the KL term to shape), and lists no layer that maps the latent back.
2. The transposed convolutions keep the table's kernel 4, stride 2, padding 1 and channels
   256 -> 128 -> 64 -> 32 -> 3, but the first and the third add ``output_padding=(1, 0)``: as
   printed they return 32 x 144 (2 -> 4 -> 8 -> 16 -> 32 rows), not the 42 x 144 input; with the
   extra row they retrace the encoder's sizes exactly (2 -> 5 -> 10 -> 21 -> 42 rows).
3. The table's "sigma" head is read as the log-variance (the usual, numerically safe
   parametrisation); the latent is sampled with the reparametrisation trick in training and is
   the mean when used as a feature.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

CROP_HEIGHT = 42
CROP_WIDTH = 144
LATENT_DIM = 32
ENCODER_CHANNELS = (3, 32, 64, 128, 256)
# Spatial size after the four stride-2 convolutions: 42x144 -> 21x72 -> 10x36 -> 5x18 -> 2x9.
BOTTLENECK_SHAPE = (256, 2, 9)
HIDDEN_DIM = 256 * 2 * 9  # h_dim of Table 2: 4608
# output_padding of each transposed convolution (deviation 2 above).
DECODER_OUTPUT_PADDING = ((1, 0), (0, 0), (1, 0), (0, 0))

__all__ = ["CROP_HEIGHT", "CROP_WIDTH", "HIDDEN_DIM", "LATENT_DIM", "VAE", "vae_loss"]


class VAE(nn.Module):
    """Table 2's visual encoder with its decoder; ``encode`` gives the 32-d feature (the mean)."""

    def __init__(self, latent_dim: int = LATENT_DIM) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        convs: list[nn.Module] = []
        for cin, cout in zip(ENCODER_CHANNELS[:-1], ENCODER_CHANNELS[1:], strict=True):
            convs += [nn.Conv2d(cin, cout, kernel_size=4, stride=2, padding=1), nn.ReLU()]
        self.encoder = nn.Sequential(*convs, nn.Flatten())
        self.mu = nn.Linear(HIDDEN_DIM, latent_dim)
        self.log_var = nn.Linear(HIDDEN_DIM, latent_dim)

        self.decoder_input = nn.Linear(latent_dim, HIDDEN_DIM)  # deviation 1
        channels = ENCODER_CHANNELS[::-1]
        deconvs: list[nn.Module] = []
        for i, (cin, cout) in enumerate(zip(channels[:-1], channels[1:], strict=True)):
            deconvs.append(
                nn.ConvTranspose2d(
                    cin, cout, kernel_size=4, stride=2, padding=1, output_padding=DECODER_OUTPUT_PADDING[i]
                )
            )
            deconvs.append(nn.ReLU() if i < len(channels) - 2 else nn.Sigmoid())
        self.decoder = nn.Sequential(nn.Unflatten(1, BOTTLENECK_SHAPE), *deconvs)

    @staticmethod
    def check_input(images: torch.Tensor) -> None:
        if images.ndim != 4 or tuple(images.shape[1:]) != (3, CROP_HEIGHT, CROP_WIDTH):
            raise ValueError(
                f"images: expected shape (N, 3, {CROP_HEIGHT}, {CROP_WIDTH}), got {tuple(images.shape)}"
            )

    def encode_distribution(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, log-variance) of q(z | image), each (N, latent_dim)."""
        self.check_input(images)
        h = self.encoder(images)
        return self.mu(h), self.log_var(h)

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """The deterministic feature: the posterior mean, (N, latent_dim)."""
        return self.encode_distribution(images)[0]

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.decoder_input(z))

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(reconstruction, mean, log-variance) with a reparametrised sample of z."""
        mu, log_var = self.encode_distribution(images)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * log_var)
        return self.decode(z), mu, log_var


def vae_loss(
    images: torch.Tensor,
    reconstruction: torch.Tensor,
    mu: torch.Tensor,
    log_var: torch.Tensor,
    kl_weight: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(total, reconstruction, KL), each a per-image mean; reconstruction is the summed squared
    pixel error, KL the closed form against N(0, I)."""
    recon = F.mse_loss(reconstruction, images, reduction="none").flatten(1).sum(1).mean()
    kl = (-0.5 * (1 + log_var - mu.pow(2) - log_var.exp()).sum(1)).mean()
    return recon + kl_weight * kl, recon, kl
