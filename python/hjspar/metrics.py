"""Learn-to-Race episode metrics as shared/L2R_TASK.md defines them, and SPAR's safety rates.

``episode_metrics`` takes an episode's per-step samples (one per environment step, after the
step) and returns:

- **ECP**, episode completion %: ``100 * centreline distance covered / (laps * lap length)``,
  at most 100 (the step that completes the laps ends a little past the line).
- **ED**, episode duration: ``T = N * dt`` seconds of simulated time.
- **AATS**, average adjusted track speed: path length of the positions / T * 3.6 (km/h). As in
  L2R's code, no adjustment is applied despite the name.
- **ADE**, average displacement error: mean over steps of the perpendicular distance from the car
  centre to the centreline segment at its nearest centreline point.
- **TrA**, trajectory admissibility: ``1 - sqrt(sum_i dt * corners_out_i / T)``.
- **TrE**, trajectory efficiency: RMS curvature of the whole centreline / RMS curvature of the
  driven path, both by central differences
  ``k = (x' y'' - y' x'') / (x'^2 + y'^2 + 1e-6)^1.5`` (``numpy.gradient`` over sample index).
- **MS**, movement smoothness: log dimensionless jerk of
  ``a = |acceleration incl. gravity| - 9.81``:
  ``ln(D / a_max^2 * sum((diff(a) / dt)^2) * dt)`` with ``D = N dt``; NaN where undefined (no
  acceleration, or none that changes: a car that never moved).

The safety rates, ``interventions_per_km`` and ``violations_per_km``, are counts over the
kilometres driven: 0 when nothing was counted (whatever the distance), NaN when something was
counted over no distance at all.

``EpisodeRecorder`` collects those samples from the env's ``info`` dicts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

GRAVITY = 9.81
ECP_MAX = 100.0
METRIC_KEYS = ("ECP", "ED", "AATS", "ADE", "TrA", "TrE", "MS")

__all__ = [
    "ECP_MAX",
    "GRAVITY",
    "METRIC_KEYS",
    "EpisodeRecorder",
    "centreline_displacement",
    "episode_completion",
    "episode_metrics",
    "interventions_per_km",
    "movement_smoothness",
    "path_curvature",
    "trajectory_efficiency",
    "violations_per_km",
]


def _as_points(a: Any, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise ValueError(f"{name}: expected an array of shape (N, 2), got shape {arr.shape}")
    if not np.all(np.isfinite(arr[:, :2])):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr[:, :2]


def path_curvature(points: np.ndarray) -> np.ndarray:
    """Signed curvature of a sampled path by central differences over the sample index."""
    p = _as_points(points, "points")
    if len(p) < 3:
        return np.zeros(len(p))
    dx, dy = np.gradient(p[:, 0]), np.gradient(p[:, 1])
    ddx, ddy = np.gradient(dx), np.gradient(dy)
    return (dx * ddy - dy * ddx) / (dx**2 + dy**2 + 1e-6) ** 1.5


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else 0.0


def trajectory_efficiency(centreline: np.ndarray, positions: np.ndarray) -> float:
    """TrE: RMS centreline curvature over RMS curvature of the driven path (nan if straight)."""
    driven = _rms(path_curvature(positions))
    return _rms(path_curvature(centreline)) / driven if driven > 0 else math.nan


def centreline_displacement(centreline: np.ndarray, positions: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Per-sample perpendicular distance to the centreline segment at the nearest centreline point.

    The centreline is a closed loop of points in race direction; the segment at point i runs to
    point i + 1.
    """
    line = _as_points(centreline, "centreline")
    pos = _as_points(positions, "positions")
    if len(line) < 2:
        raise ValueError("centreline: needs at least 2 points")
    out = np.empty(len(pos))
    for start in range(0, len(pos), chunk):
        block = pos[start : start + chunk]
        d2 = ((block[:, None, :] - line[None, :, :]) ** 2).sum(axis=-1)
        nearest = np.argmin(d2, axis=1)
        a, b = line[nearest], line[(nearest + 1) % len(line)]
        direction = b - a
        rel = block - a
        cross = direction[:, 0] * rel[:, 1] - direction[:, 1] * rel[:, 0]
        out[start : start + chunk] = np.abs(cross) / np.maximum(np.linalg.norm(direction, axis=1), 1e-12)
    return out


def movement_smoothness(accelerations: np.ndarray, dt: float) -> float:
    """MS: ln(D / a_max^2 * sum((diff(a) / dt)^2) * dt), a = |acceleration incl. gravity| - 9.81.

    nan where undefined: fewer than 2 samples, no acceleration at all (a_max = 0), or no jerk
    (a constant a: the log of zero; a stuck car).
    """
    acc = np.asarray(accelerations, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] != 3:
        raise ValueError(f"accelerations: expected shape (N, 3), got {acc.shape}")
    a = np.linalg.norm(acc, axis=1) - GRAVITY
    if len(a) < 2:
        return math.nan
    peak = float(np.max(np.abs(a)))
    jerk_energy = float(np.sum((np.diff(a) / dt) ** 2) * dt)
    duration = len(a) * dt
    if peak == 0.0:
        return math.nan
    value = duration / peak**2 * jerk_energy
    return math.log(value) if value > 0 else math.nan


def episode_completion(distance_covered_m: float, lap_length_m: float, laps_required: int = 1) -> float:
    """ECP: centreline distance covered as a percentage of the laps asked for, at most 100."""
    return min(ECP_MAX, 100.0 * float(distance_covered_m) / (laps_required * lap_length_m))


def episode_metrics(
    positions: np.ndarray,
    *,
    dt: float,
    corners_off: np.ndarray,
    accelerations: np.ndarray,
    distance_covered_m: float,
    lap_length_m: float,
    centreline: np.ndarray,
    laps_required: int = 1,
    start_position: np.ndarray | None = None,
) -> dict[str, float]:
    """L2R's metrics of one episode from its N per-step samples.

    Args:
        positions: (N, 2) car centre after each step, metres.
        dt: simulated seconds per step.
        corners_off: (N,) footprint corners off track after each step (0..4), the terminating step
            included.
        accelerations: (N, 3) acceleration including gravity (the L2R state's entries 6:9).
        distance_covered_m: centreline distance covered over the episode (``info["progress_m"]``
            of the last step).
        lap_length_m: the track's centreline length.
        centreline: (M, 2) centreline points of the closed track, in race direction.
        laps_required: laps the episode asked for (SPAR: 1).
        start_position: optional (2,) position before the first step; when given, the path
            length (AATS) includes the first step's displacement.

    Returns:
        A dict with keys ECP, ED, AATS, ADE, TrA, TrE, MS (floats; nan where undefined).
    """
    pos = _as_points(positions, "positions")
    n = len(pos)
    if n == 0:
        raise ValueError("positions: an episode needs at least one step")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt: expected a positive step length, got {dt}")
    corners = np.asarray(corners_off, dtype=np.float64)
    if corners.shape != (n,):
        raise ValueError(f"corners_off: expected shape ({n},), got {corners.shape}")
    if np.any((corners < 0) | (corners > 4)):
        raise ValueError("corners_off: values must lie in 0..4")
    acc = np.asarray(accelerations, dtype=np.float64)
    if acc.shape != (n, 3):
        raise ValueError(f"accelerations: expected shape ({n}, 3), got {acc.shape}")
    if not (lap_length_m > 0):
        raise ValueError(f"lap_length_m: expected a positive length, got {lap_length_m}")
    if laps_required < 1:
        raise ValueError(f"laps_required: expected >= 1, got {laps_required}")

    duration = n * dt
    path = pos if start_position is None else np.vstack([np.asarray(start_position, float)[:2], pos])
    path_length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    return {
        "ECP": episode_completion(distance_covered_m, lap_length_m, laps_required),
        "ED": duration,
        "AATS": path_length / duration * 3.6,
        "ADE": float(np.mean(centreline_displacement(centreline, pos))),
        "TrA": 1.0 - math.sqrt(float(np.sum(dt * corners)) / duration),
        "TrE": trajectory_efficiency(centreline, pos),
        "MS": movement_smoothness(acc, dt),
    }


def interventions_per_km(interventions: int | float, distance_m: float) -> float:
    """Safety-controller interventions per kilometre driven (SPAR's Fig. 3)."""
    return _per_km(interventions, distance_m, "interventions")


def violations_per_km(violations: int | float, distance_m: float) -> float:
    """Episodes ended out of bounds (or in collision) per kilometre driven."""
    return _per_km(violations, distance_m, "violations")


def _per_km(count: int | float, distance_m: float, name: str) -> float:
    """count / km: 0 for a count of 0 at any distance, NaN for a count over no distance."""
    if not count >= 0:
        raise ValueError(f"{name}: expected a count >= 0, got {count}")
    if count == 0:
        return 0.0
    if not distance_m > 0:
        return math.nan
    return float(count) / (distance_m / 1000.0)


@dataclasses.dataclass
class EpisodeRecorder:
    """Collects the per-step samples ``episode_metrics`` needs from the env's ``info`` dicts.

    Usage::

        rec = EpisodeRecorder()
        obs, info = env.reset(seed=0)
        rec.start(info)
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs))
            rec.add(info)
        metrics = rec.metrics(env.unwrapped.centreline_points, env.unwrapped.track_length)
    """

    positions: list[np.ndarray] = dataclasses.field(default_factory=list)
    corners_off: list[int] = dataclasses.field(default_factory=list)
    accelerations: list[np.ndarray] = dataclasses.field(default_factory=list)
    start_position: np.ndarray | None = None
    distance_covered_m: float = 0.0
    dt: float = 0.1
    laps_required: int = 1

    def start(self, info: Mapping[str, Any]) -> None:
        """Begins an episode from the info of ``reset``."""
        self.positions.clear()
        self.corners_off.clear()
        self.accelerations.clear()
        self.start_position = np.asarray(info["state"][:2], dtype=np.float64).copy()
        self.distance_covered_m = 0.0
        self.dt = float(info.get("dt", self.dt))
        self.laps_required = int(info.get("laps_required", self.laps_required))

    def add(self, info: Mapping[str, Any]) -> None:
        """Records one step's info."""
        self.positions.append(np.asarray(info["state"][:2], dtype=np.float64).copy())
        self.corners_off.append(int(info["corners_off"]))
        self.accelerations.append(np.asarray(info["acceleration"], dtype=np.float64).copy())
        self.distance_covered_m = float(info["progress_m"])

    def __len__(self) -> int:
        return len(self.positions)

    def metrics(self, centreline: np.ndarray, lap_length_m: float) -> dict[str, float]:
        """The L2R metrics of the recorded episode."""
        return episode_metrics(
            np.asarray(self.positions),
            dt=self.dt,
            corners_off=np.asarray(self.corners_off),
            accelerations=np.asarray(self.accelerations),
            distance_covered_m=self.distance_covered_m,
            lap_length_m=lap_length_m,
            centreline=centreline,
            laps_required=self.laps_required,
            start_position=self.start_position,
        )
