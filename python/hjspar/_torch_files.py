"""Reading the torch files hjspar writes (VAE, safety critic, checkpoints' learner state) without
running code: ``torch.load(weights_only=True)``, with a one-line reason where a file is refused."""

from __future__ import annotations

import os
import pickle
import zipfile
from typing import Any

import torch

__all__ = ["load_weights"]


def load_weights(path: str | os.PathLike[str], what: str) -> Any:
    """The tensors and plain containers of a ``torch.save`` file; ValueError "PATH: not a readable
    WHAT (why)" where it cannot be read or would need more than tensors to unpickle."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as err:
        raise ValueError(f"{path}: not a readable {what} ({_reason(path, err)})") from err


def _reason(path: str | os.PathLike[str], err: Exception) -> str:
    if isinstance(err, OSError):
        return err.strerror or str(err)
    try:
        written_by_torch = zipfile.is_zipfile(path)
    except OSError:
        written_by_torch = False
    if not written_by_torch:
        return "not a file written by torch.save, or a truncated one"
    if isinstance(err, pickle.UnpicklingError) or "Weights only load failed" in str(err):
        return "it holds objects other than tensors and plain containers, which could run code: refused"
    return " ".join(str(err).split())[:200]
