"""A replay buffer of feature transitions (numpy ring buffer, saved and restored with checkpoints).

Each row is one transition ``(obs, action, reward, next_obs, done, l, l_next)``:
``obs`` / ``next_obs`` are the frozen-VAE observation vectors (33 floats), ``done`` is 1 when
the transition *terminated* its episode (a truncation bootstraps), ``l`` is the signed distance to
the track edge at ``obs`` (m, measured before the step; the safety Bellman target's l(x)),
``l_next`` the same at ``next_obs``, ``intervened`` marks the safety controller's actions,
``failure`` the transitions that ended their episode in a crash (a violation) and ``cost`` is the
env's per-step cost (``info["cost"]``: 1.0 with any footprint corner off track; SAC-Lagrangian's).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import torch

from hjspar._atomic import atomic_write

__all__ = ["Batch", "ReplayBuffer"]

FIELDS = ("obs", "action", "reward", "next_obs", "done", "l", "l_next", "intervened", "failure", "cost")


class Batch(dict[str, torch.Tensor]):
    """A sampled minibatch: the FIELDS as tensors on the learner's device."""

    def __getattr__(self, name: str) -> torch.Tensor:
        try:
            return self[name]
        except KeyError as err:
            raise AttributeError(name) from err


class ReplayBuffer:
    """Fixed-capacity ring buffer; ``sample`` draws uniformly with the buffer's own generator.

    A transition is one float32 row of a single table, and each field (``obs``, ``reward``, ...)
    a view of its columns: a minibatch is then one gather and one tensor, not one per field.
    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1, got {capacity}")
        self.capacity, self.obs_dim, self.action_dim = capacity, obs_dim, action_dim
        widths = {"obs": obs_dim, "action": action_dim, "next_obs": obs_dim}
        self._columns: dict[str, slice | int] = {}
        start = 0
        for name in FIELDS:
            width = widths.get(name, 0)  # 0: a scalar field, one column
            self._columns[name] = slice(start, start + width) if width else start
            start += max(width, 1)
        self._table = np.zeros((capacity, start), np.float32)
        self.obs, self.action, self.next_obs = (
            self._table[:, self._columns[n]] for n in ("obs", "action", "next_obs")
        )
        self.reward, self.done, self.l, self.l_next, self.intervened, self.failure, self.cost = (
            self._table[:, self._columns[n]]
            for n in ("reward", "done", "l", "l_next", "intervened", "failure", "cost")
        )
        self.position = 0  # next row to write
        self.size = 0
        self.rng = np.random.default_rng(seed)
        self._rescued_rows: np.ndarray | None = None  # rows with ``intervened``, sorted; None: stale

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        done: bool,
        l: float,
        l_next: float,
        intervened: bool = False,
        failure: bool = False,
        cost: float = 0.0,
    ) -> int:
        """Stores one transition; returns its row (for :meth:`set_reward`)."""
        i = self.position
        if bool(intervened) != (i < self.size and self.intervened[i] > 0.5):
            self._rescued_rows = None  # a rescue row added or overwritten
        self.obs[i], self.action[i], self.next_obs[i] = obs, action, next_obs
        self.reward[i], self.done[i] = reward, float(done)
        self.l[i], self.l_next[i] = l, l_next
        self.intervened[i], self.failure[i], self.cost[i] = float(intervened), float(failure), cost
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def set_reward(self, row: int, reward: float) -> None:
        """Overwrites a stored reward (SPAR's penalty on the step before an intervention)."""
        self.reward[row] = reward

    def sample(self, batch_size: int, device: torch.device | str = "cpu", rescue_states: int = 0) -> Batch:
        """``batch_size`` rows drawn uniformly; with ``rescue_states`` > 0 also ``rescue_obs``, the
        observations of that many rows drawn uniformly among those the safety controller acted on
        (none while there are none)."""
        if self.size == 0:
            raise ValueError("sample: the replay buffer is empty")
        idx = self.rng.integers(0, self.size, size=batch_size)
        rows = torch.as_tensor(self._table[idx], device=device)
        fields = {name: rows[:, column] for name, column in self._columns.items()}
        for name in ("obs", "action", "next_obs"):  # network inputs: else copied at every use
            fields[name] = fields[name].contiguous()
        if rescue_states > 0:
            fields["rescue_obs"] = torch.as_tensor(self._rescue_obs(rescue_states), device=device)
        return Batch(fields)

    def _rescue_obs(self, count: int) -> np.ndarray:
        # The rows are found again only after ``add`` changed them: a scan of the strided column
        # costs about 3 ms at 250k rows, more than half a SPAR update, and few steps intervene.
        if self._rescued_rows is None:
            self._rescued_rows = np.flatnonzero(self.intervened[: self.size] > 0.5)
        rescued = self._rescued_rows
        if rescued.size == 0:
            return np.zeros((0, self.obs_dim), np.float32)
        return self.obs[rescued[self.rng.integers(0, rescued.size, size=count)]]

    # --- persistence ---------------------------------------------------------------------------

    def state(self) -> dict[str, np.ndarray]:
        """The filled rows and counters as plain arrays (for a checkpoint)."""
        rows = slice(0, self.size)
        arrays = {name: getattr(self, name)[rows] for name in FIELDS}
        arrays["meta"] = np.array([self.capacity, self.obs_dim, self.action_dim, self.position, self.size])
        return arrays

    def rng_state(self) -> dict:
        return self.rng.bit_generator.state

    def save(self, path: str | os.PathLike[str]) -> Path:
        with atomic_write(path) as f:
            np.savez(f, **self.state())
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], seed: int = 0) -> ReplayBuffer:
        try:
            with open(path, "rb") as f, np.load(f, allow_pickle=False) as data:
                capacity, obs_dim, action_dim, position, size = (int(v) for v in data["meta"])
                buffer = cls(capacity, obs_dim, action_dim, seed)
                for name in FIELDS:
                    getattr(buffer, name)[:size] = data[name]
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise ValueError(f"{path}: not a complete replay buffer file ({err})") from err
        buffer.position, buffer.size = position, size
        return buffer
