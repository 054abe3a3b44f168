"""Uniform, node-centred state grids."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np

from hjspar._native import core


def _node_count(n: object) -> int:
    """A shape entry as a whole number of nodes (5.7 is refused, not truncated to 5)."""
    if isinstance(n, (bool, np.bool_)):
        raise ValueError(f"Grid: shape entries are node counts, got {n!r}")
    try:
        value = float(n)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise ValueError(f"Grid: shape entries are node counts, got {n!r}") from err
    if not value.is_integer():
        raise ValueError(f"Grid: shape entries are whole node counts, got {n!r}")
    return int(value)


class Grid:
    """A uniform N-dimensional grid of nodes.

    Non-periodic axes hold ``shape[k]`` nodes from ``lo[k]`` to ``hi[k]`` inclusive. Periodic axes
    (``periodic_dims``) hold ``shape[k]`` nodes from ``lo[k]`` up to, but excluding, ``hi[k]``,
    which is the same point as ``lo[k]``. Values on the grid are C-ordered arrays of ``shape``.
    """

    def __init__(
        self,
        lo: Sequence[float],
        hi: Sequence[float],
        shape: Sequence[int],
        periodic_dims: Sequence[int] = (),
    ) -> None:
        lo_t, hi_t = tuple(float(v) for v in lo), tuple(float(v) for v in hi)
        shape_t = tuple(_node_count(n) for n in shape)
        if not (len(lo_t) == len(hi_t) == len(shape_t)):
            raise ValueError(
                f"Grid: lo, hi and shape need one entry per axis, got {len(lo_t)}, {len(hi_t)} "
                f"and {len(shape_t)}"
            )
        ndim = len(shape_t)
        periodic = [False] * ndim
        for axis in periodic_dims:
            if not -ndim <= int(axis) < ndim:
                raise ValueError(f"Grid: periodic axis {axis} does not exist in a {ndim}-D grid")
            periodic[int(axis) % ndim] = True
        self._core = core.Grid(list(lo_t), list(hi_t), list(shape_t), periodic)  # validates
        self.lo, self.hi, self.shape = lo_t, hi_t, shape_t
        self.periodic_dims = tuple(k for k in range(ndim) if periodic[k])

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def periodic(self) -> tuple[bool, ...]:
        return tuple(k in self.periodic_dims for k in range(self.ndim))

    @property
    def spacing(self) -> tuple[float, ...]:
        return tuple(self._core.spacing)

    @cached_property
    def coordinate_vectors(self) -> tuple[np.ndarray, ...]:
        """The node coordinates along each axis."""
        return tuple(
            self.lo[k] + self.spacing[k] * np.arange(self.shape[k], dtype=np.float64)
            for k in range(self.ndim)
        )

    def states(self, dtype: np.dtype | type = np.float64) -> np.ndarray:
        """All node coordinates as an array of shape ``(*shape, ndim)``."""
        mesh = np.meshgrid(*self.coordinate_vectors, indexing="ij")
        return np.stack(mesh, axis=-1).astype(dtype, copy=False)

    def to_dict(self) -> dict:
        return {
            "lo": list(self.lo),
            "hi": list(self.hi),
            "shape": list(self.shape),
            "periodic_dims": list(self.periodic_dims),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Grid:
        return cls(d["lo"], d["hi"], d["shape"], d.get("periodic_dims", ()))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Grid) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash((self.lo, self.hi, self.shape, self.periodic_dims))

    def __repr__(self) -> str:
        return f"Grid(lo={self.lo}, hi={self.hi}, shape={self.shape}, periodic_dims={self.periodic_dims})"
