"""A classical driver: pure pursuit on the centreline with a curvature-limited speed profile.

The yardstick for speed (the "MPC" row of the SPAR paper's Table 4: L2R's MPC averaged
45.1 km/h on Thruxton). It needs only the true state and the track: steering chases a point a
speed-dependent distance ahead on the centreline; the speed target is the largest speed whose
lateral acceleration on the (smoothed) centreline stays under ``lateral_accel``, limited by the
braking and drive capability ahead (a backward and a forward pass over the lap).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hjspar import vehicle

__all__ = ["PurePursuitDriver", "speed_profile"]


def speed_profile(
    curvature: np.ndarray,
    spacing: float,
    *,
    lateral_accel: float,
    braking: float,
    drive: float,
    top_speed: float,
) -> np.ndarray:
    """Speeds (m/s) along a closed lap sampled every ``spacing`` m with the given curvature.

    The corner limit ``sqrt(lateral_accel / |k|)``, then a backward pass (reach every corner at
    its limit braking at ``braking`` m/s^2) and a forward pass (accelerate at ``drive``), each
    run twice around the loop so the lap closes.
    """
    k = np.abs(np.asarray(curvature, dtype=np.float64))
    v = np.minimum(np.sqrt(lateral_accel / np.maximum(k, 1e-9)), top_speed)
    n = len(v)
    for _ in range(2):
        for i in range(2 * n - 1, -1, -1):
            j, nxt = i % n, (i + 1) % n
            v[j] = min(v[j], math.sqrt(v[nxt] ** 2 + 2 * braking * spacing))
    for _ in range(2):
        for i in range(1, 2 * n + 1):
            j, prev = i % n, (i - 1) % n
            v[j] = min(v[j], math.sqrt(v[prev] ** 2 + 2 * drive * spacing))
    return v


@dataclasses.dataclass
class PurePursuitDriver:
    """Pure pursuit on a track's centreline with a curvature speed profile.

    Call ``act(observation, info)`` with the env's ``info`` (it reads ``state`` = [x, y, v, psi]
    and ``s``; the observation is not used); it returns the normalised action [steer, accel].

    Attributes:
        track: the C++ track (``env.unwrapped.track``).
        lateral_accel: m/s^2 allowed in corners (the profile's grip budget).
        braking: m/s^2 assumed available to slow for corners.
        drive: m/s^2 assumed when accelerating out of corners.
        top_speed: m/s cap.
        lookahead_time: s of travel to the pursuit point; ``min_lookahead`` m at low speed.
        speed_gain: m/s^2 of accel command per m/s of speed error.
        preview_time: s ahead at which the speed profile is read (for the actuator lag).
        smoothing: m of centreline the curvature is averaged over.
    """

    track: Any
    lateral_accel: float = 11.0
    braking: float = 9.0
    drive: float = 5.0
    top_speed: float = 60.0
    lookahead_time: float = 0.55
    min_lookahead: float = 5.0
    speed_gain: float = 2.0
    preview_time: float = 0.5
    smoothing: float = 20.0
    spacing: float = 0.5

    def __post_init__(self) -> None:
        length = float(self.track.length)
        count = max(16, round(length / self.spacing))
        self._ds = length / count
        s = np.arange(count) * self._ds
        self._xy = self.track.position(s)
        raw = self.track.curvature(s)
        window = max(1, round(self.smoothing / self._ds))
        kernel = np.ones(window) / window
        padded = np.concatenate([raw[-window:], raw, raw[:window]])
        smooth = np.convolve(padded, kernel, mode="same")[window:-window]
        self.profile = speed_profile(
            smooth,
            self._ds,
            lateral_accel=self.lateral_accel,
            braking=self.braking,
            drive=self.drive,
            top_speed=self.top_speed,
        )
        self._length = length

    def target_speed(self, s: float) -> float:
        return float(self.profile[int(round((s % self._length) / self._ds)) % len(self.profile)])

    def act(self, observation: Any, info: Mapping[str, Any], deterministic: bool = True) -> np.ndarray:
        x, y, v, psi = (float(c) for c in info["state"])
        s = float(info["s"])
        lookahead = max(self.min_lookahead, self.lookahead_time * v)
        tx, ty = self._xy[int(round(((s + lookahead) % self._length) / self._ds)) % len(self._xy)]
        alpha = math.atan2(ty - y, tx - x) - psi
        alpha = math.remainder(alpha, 2 * math.pi)
        distance = max(math.hypot(tx - x, ty - y), 1e-3)
        wheel_angle = math.atan(2 * vehicle.WHEELBASE * math.sin(alpha) / distance)
        steer = float(np.clip(wheel_angle / vehicle.MAX_STEER, -1.0, 1.0))
        v_ref = self.target_speed(s + v * self.preview_time)
        accel = self.speed_gain * (v_ref - v)
        accel_norm = accel / vehicle.ACCEL_MAX if accel >= 0 else accel / -vehicle.ACCEL_MIN
        return np.array([steer, float(np.clip(accel_norm, -1.0, 1.0))], dtype=np.float32)
