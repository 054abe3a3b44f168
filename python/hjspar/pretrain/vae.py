"""VAE pretraining on a subset of a dataset's frames, with a figure of frames and reconstructions.

The frames (SPAR's 42x144 crops) are read once into memory (20k frames: 360 MB); 5% are held
out for the validation loss and the figure. Training stops after ``epochs`` or ``time_limit_s``,
whichever comes first; the weights are written after every epoch (atomically), so an interrupted
run keeps its last finished epoch.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hjspar.nn.features import crops_to_tensor, save_vae
from hjspar.nn.vae import VAE, vae_loss

__all__ = ["VAEPretrainConfig", "pretrain_vae", "reconstruction_figure", "sample_frames"]


@dataclasses.dataclass
class VAEPretrainConfig:
    """Attributes:
    frames: dataset frames to train on (a random subset; all if the set is smaller).
    epochs: passes over them.
    batch_size, lr: Adam minibatch and learning rate.
    kl_weight: beta of the KL term (1: the plain VAE).
    validation_fraction: frames held out for the validation loss and the figure.
    time_limit_s: stop after this many seconds of training (the epoch in progress is dropped);
        None (the default): train all ``epochs``, so that the result depends on the data and the
        seed only, never on the machine's speed.
    seed: subset, split, initialisation and sampling.
    torch_threads: intra-op threads (None: torch's default).
    """

    frames: int = 20_000
    epochs: int = 10
    batch_size: int = 64
    lr: float = 1e-3
    kl_weight: float = 1.0
    validation_fraction: float = 0.05
    time_limit_s: float | None = None
    seed: int = 0
    torch_threads: int | None = None

    def __post_init__(self) -> None:
        if self.frames < 2 or self.epochs < 1 or self.batch_size < 1:
            raise ValueError("frames (>= 2), epochs and batch_size (>= 1) must be positive")
        if not 0 < self.validation_fraction < 1:
            raise ValueError(f"validation_fraction: expected in (0, 1), got {self.validation_fraction}")


def sample_frames(dataset: Any, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` frames drawn without replacement (sorted reads: the shards are memory-mapped)."""
    n = len(dataset)
    if n == 0:
        raise ValueError("dataset: holds no records")
    index = np.sort(rng.choice(n, size=min(count, n), replace=False))
    return dataset["image"][index]


@torch.no_grad()
def evaluate(vae: VAE, frames: np.ndarray, device: torch.device, batch_size: int, kl_weight: float) -> float:
    vae.eval()
    total = 0.0
    for start in range(0, len(frames), batch_size):
        x = crops_to_tensor(frames[start : start + batch_size], device)
        mu, log_var = vae.encode_distribution(x)
        loss, _, _ = vae_loss(x, vae.decode(mu), mu, log_var, kl_weight)
        total += float(loss) * len(x)
    vae.train()
    return total / len(frames)


def pretrain_vae(
    dataset: Any,
    output: str | Path,
    config: VAEPretrainConfig | None = None,
    device: torch.device | str = "cpu",
    log: Callable[[str], None] = print,
) -> tuple[VAE, list[dict[str, float]]]:
    """Trains a VAE on the dataset's frames; writes it to ``output`` and returns it with the
    per-epoch history (train / validation loss per frame, seconds)."""
    cfg = config or VAEPretrainConfig()
    if cfg.torch_threads is not None:
        torch.set_num_threads(cfg.torch_threads)
    device = torch.device(device)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    frames = sample_frames(dataset, cfg.frames, rng)
    order = rng.permutation(len(frames))
    n_val = max(1, int(round(cfg.validation_fraction * len(frames))))
    val, train = frames[order[:n_val]], frames[order[n_val:]]
    log(f"VAE: {len(train)} training frames, {len(val)} held out")

    vae = VAE().to(device)
    optimizer = torch.optim.Adam(vae.parameters(), lr=cfg.lr)
    history: list[dict[str, float]] = []
    start = time.perf_counter()
    for epoch in range(cfg.epochs):
        total, seen, stopped = 0.0, 0, False
        perm = rng.permutation(len(train))
        for i in range(0, len(perm), cfg.batch_size):
            x = crops_to_tensor(train[np.sort(perm[i : i + cfg.batch_size])], device)
            reconstruction, mu, log_var = vae(x)
            loss, _, _ = vae_loss(x, reconstruction, mu, log_var, cfg.kl_weight)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total, seen = total + loss.item() * len(x), seen + len(x)
            if (i // cfg.batch_size) % 50 == 49:
                log(f"VAE epoch {epoch + 1}: {seen}/{len(train)} frames, loss {total / seen:.1f} per frame")
            if cfg.time_limit_s is not None and time.perf_counter() - start > cfg.time_limit_s:
                stopped = True
                break
        if stopped and history:
            log(f"VAE: time limit reached during epoch {epoch + 1}; keeping epoch {epoch}")
            break
        # no wall-clock time in the file: the same data and config write the same bytes
        record = {
            "epoch": epoch + 1,
            "train_loss": total / max(seen, 1),
            "validation_loss": evaluate(vae, val, device, 256, cfg.kl_weight),
        }
        history.append(record)
        log(
            f"VAE epoch {epoch + 1}: train {record['train_loss']:.1f}, validation "
            f"{record['validation_loss']:.1f} per frame ({time.perf_counter() - start:.0f} s)"
        )
        save_vae(vae, output, {"config": dataclasses.asdict(cfg), "history": history})
        if stopped:
            break
    vae.eval()
    reconstruction_figure(vae, val[:8], Path(output).with_suffix(".png"), device)
    return vae, history


@torch.no_grad()
def reconstruction_figure(
    vae: VAE, frames: np.ndarray, path: str | Path, device: torch.device | str = "cpu"
) -> Path:
    """Held-out frames (top row) and their reconstructions from the posterior mean (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hjspar._atomic import atomic_write

    x = crops_to_tensor(frames, torch.device(device))
    recon = vae.decode(vae.encode(x)).permute(0, 2, 3, 1).cpu().numpy()
    n = len(frames)
    fig, axes = plt.subplots(2, n, figsize=(2.2 * n, 1.6), squeeze=False)
    for j in range(n):
        for row, image in ((0, frames[j]), (1, recon[j])):
            axes[row, j].imshow(image)
            axes[row, j].axis("off")
    axes[0, 0].set_title("frames", fontsize=8, loc="left")
    axes[1, 0].set_title("reconstructions", fontsize=8, loc="left")
    fig.tight_layout()
    with atomic_write(path) as f:
        fig.savefig(f, format="png", dpi=120)
    plt.close(fig)
    return Path(path)
