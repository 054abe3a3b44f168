"""The frozen-VAE feature extractor: camera frames and speed -> the agents' observation vectors.

SPAR's release froze the pretrained VAE for every agent, so the replay buffer stores the 33-d
observation vector (VAE mean, 32, then the speed in m/s) instead of frames; each network's own
speed encoder then makes the paper's 40-d feature (``hjspar.nn.networks``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hjspar._atomic import atomic_write
from hjspar._torch_files import load_weights
from hjspar.nn.networks import OBSERVATION_DIM
from hjspar.nn.vae import CROP_HEIGHT, CROP_WIDTH, VAE

VAE_FORMAT = "hjspar.vae"
VAE_VERSION = 1
FRAME_SHAPE = (144, 192, 3)  # SPAR's camera: 192 x 144

__all__ = ["FeatureExtractor", "load_vae", "save_vae", "select_device"]


def select_device(name: str = "auto") -> torch.device:
    """``"auto"``: CUDA when available, else CPU; otherwise the named torch device."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError as err:
        raise ValueError(f"device: {err}") from err
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r}: this torch build sees no CUDA GPU; use cpu or auto")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"device {name!r}: there are {torch.cuda.device_count()} CUDA GPU(s)")
    return device


def save_vae(vae: VAE, path: str | os.PathLike[str], info: Mapping[str, Any] | None = None) -> Path:
    """Writes the VAE's weights with a format tag (atomically)."""
    payload = {
        "format": VAE_FORMAT,
        "version": VAE_VERSION,
        "latent_dim": vae.latent_dim,
        "state_dict": {k: v.detach().cpu() for k, v in vae.state_dict().items()},
        "info": dict(info or {}),
    }
    with atomic_write(path) as f:
        torch.save(payload, f)
    return Path(path)


def load_vae(path: str | os.PathLike[str], device: torch.device | str = "cpu") -> VAE:
    """Reads a file of :func:`save_vae` (``hjspar-pretrain vae``), in eval mode."""
    payload = load_weights(path, "VAE file")
    if not isinstance(payload, dict) or payload.get("format") != VAE_FORMAT:
        raise ValueError(f"{path}: not an hjspar VAE file (expected format {VAE_FORMAT!r})")
    try:
        vae = VAE(int(payload["latent_dim"]))
        vae.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, RuntimeError) as err:
        raise ValueError(f"{path}: a damaged VAE file ({' '.join(str(err).split())[:300]})") from err
    return vae.to(device).eval()


def crops_to_tensor(crops: np.ndarray, device: torch.device) -> torch.Tensor:
    """(N, 42, 144, 3) uint8 crops -> (N, 3, 42, 144) floats in [0, 1] on ``device``."""
    if crops.ndim != 4 or crops.shape[1:] != (CROP_HEIGHT, CROP_WIDTH, 3) or crops.dtype != np.uint8:
        raise ValueError(
            f"crops: expected uint8 of shape (N, {CROP_HEIGHT}, {CROP_WIDTH}, 3), "
            f"got {crops.dtype} {crops.shape}"
        )
    t = torch.from_numpy(np.ascontiguousarray(crops)).to(device)
    # contiguous NCHW: a permuted (channels-last strided) input makes every conv about 2x slower
    return t.permute(0, 3, 1, 2).contiguous().float().div_(255.0)


class FeatureExtractor:
    """A frozen VAE turning SPAR crops and speeds into (N, 33) float32 observation vectors."""

    def __init__(self, vae: VAE, device: torch.device | str = "cpu", batch_size: int = 512) -> None:
        self.device = torch.device(device)
        self.vae = vae.to(self.device).eval()
        for p in self.vae.parameters():
            p.requires_grad_(False)
        self.batch_size = batch_size

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], device: torch.device | str = "cpu") -> FeatureExtractor:
        return cls(load_vae(path, device), device)

    @torch.no_grad()
    def encode_crops(self, crops: np.ndarray, speeds: np.ndarray) -> np.ndarray:
        """(N, 42, 144, 3) uint8 crops and (N,) speeds (m/s) -> (N, 33) float32."""
        speeds = np.asarray(speeds, dtype=np.float32).reshape(-1)
        if len(speeds) != len(crops):
            raise ValueError(f"speeds: expected {len(crops)} values (one per crop), got {len(speeds)}")
        out = np.empty((len(crops), OBSERVATION_DIM), dtype=np.float32)
        for start in range(0, len(crops), self.batch_size):
            block = crops_to_tensor(crops[start : start + self.batch_size], self.device)
            out[start : start + len(block), :-1] = self.vae.encode(block).cpu().numpy()
        out[:, -1] = speeds
        return out

    def encode_frames(self, frames: np.ndarray, speeds: np.ndarray) -> np.ndarray:
        """(N, 144, 192, 3) uint8 camera frames (SPAR's size) -> (N, 33): crop, then encode."""
        from hjspar.data import spar_crop

        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[1:] != FRAME_SHAPE:
            raise ValueError(f"frames: expected shape (N, {FRAME_SHAPE}), got {frames.shape}")
        return self.encode_crops(spar_crop(frames), speeds)

    def observation(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """One env observation (``image`` 144x192x3, ``speed``) -> its (33,) vector."""
        return self.encode_frames(obs["image"][None], np.asarray(obs["speed"]).reshape(1))[0]
