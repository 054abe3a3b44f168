"""Where the learned safety value departs from the HJ one: V_S - V_HJ binned by a state quantity.

SPAR's claim is that the online update corrects a nominal value that is wrong in places. The
trainer records, at every step of a SPAR run with an HJ value file, the learned V_S(x) (the
intervention test's value), the HJ value at the true state, the speed and the signed distance to
the edge l(x); every log interval it writes the mean of V_S - V_HJ per speed bin and per l bin
(negative: the learned value is more conservative than the nominal model's there) to
``critic_gap.csv`` and TensorBoard (``critic_gap/``).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["GAP_COLUMNS", "L_EDGES", "SPEED_EDGES", "bin_label", "binned_gap", "read_gap_rows"]

SPEED_EDGES = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, np.inf)  # m/s
L_EDGES = (-np.inf, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, np.inf)  # m from the edge
GAP_COLUMNS = ("step", "by", "bin", "count", "gap_mean", "gap_std")


def bin_label(low: float, high: float) -> str:
    """'5-10', '30+', '<0' for the bin [low, high)."""
    if np.isinf(high):
        return f"{low:g}+"
    if np.isinf(low):
        return f"<{high:g}"
    return f"{low:g}-{high:g}"


def binned_gap(
    gap: np.ndarray, quantity: np.ndarray, edges: Sequence[float], step: int, by: str
) -> list[dict[str, Any]]:
    """One row per non-empty bin [edges[i], edges[i+1]) of ``quantity``: the count, mean and std
    of ``gap`` there."""
    gap, quantity = np.asarray(gap, np.float64), np.asarray(quantity, np.float64)
    if gap.shape != quantity.shape:
        raise ValueError(f"gap and quantity: expected the same shape, got {gap.shape} and {quantity.shape}")
    rows = []
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        inside = (quantity >= low) & (quantity < high) & np.isfinite(gap)
        if inside.any():
            values = gap[inside]
            rows.append(
                {
                    "step": step,
                    "by": by,
                    "bin": bin_label(low, high),
                    "count": int(inside.sum()),
                    "gap_mean": float(values.mean()),
                    "gap_std": float(values.std()),
                }
            )
    return rows


def read_gap_rows(path: Path, up_to: int) -> list[dict[str, Any]]:
    """The rows of a ``critic_gap.csv`` logged at or before step ``up_to`` (a resumed run drops
    what it logged after its checkpoint and logs it again)."""
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [row for row in csv.DictReader(f) if int(row["step"]) <= up_to]
