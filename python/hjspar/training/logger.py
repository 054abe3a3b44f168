"""Run logs: TensorBoard scalars (when tensorboard is installed), CSV tables, a progress line."""

from __future__ import annotations

import csv
import io
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hjspar._atomic import atomic_write

__all__ = ["Progress", "ScalarWriter", "write_csv"]


class ScalarWriter:
    """TensorBoard's SummaryWriter under RUNDIR, or nothing (one notice) without tensorboard."""

    def __init__(self, logdir: Path, purge_step: int | None = None) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            print("note: tensorboard is not installed; TensorBoard logs are off (CSV logs are kept)")
            self._writer = None
        else:
            self._writer = SummaryWriter(str(logdir), purge_step=purge_step)

    def scalars(self, values: Mapping[str, float], step: int, prefix: str = "") -> None:
        if self._writer is None:
            return
        for name, value in values.items():
            self._writer.add_scalar(prefix + name, float(value), step)

    def flush(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Writes the whole table atomically (readers never see a half-written file)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_write(path, "w") as f:
        f.write(buffer.getvalue())


class Progress:
    """A tqdm bar when tqdm is importable, else a status line every ``log_interval`` steps."""

    def __init__(self, total: int, initial: int, enabled: bool = True) -> None:
        self.enabled = enabled
        self._bar = None
        self._start, self._initial, self.total = time.perf_counter(), initial, total
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                pass
            else:
                self._bar = tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True)

    def update(self, step: int, status: Mapping[str, float]) -> None:
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.n = step
            self._bar.set_postfix({k: f"{v:.3g}" for k, v in status.items()}, refresh=True)
            return
        rate = (step - self._initial) / max(time.perf_counter() - self._start, 1e-9)
        fields = " ".join(f"{k}={v:.3g}" for k, v in status.items())
        print(f"step {step}/{self.total} ({rate:.0f} steps/s) {fields}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
