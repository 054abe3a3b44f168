"""Safety labels from the simulator itself: does the HJ safe controller, driving the *true*
(dynamic) car from a state, keep it on track?

SPAR's point is that the nominal model's value is only approximately right for the real car. To
score a critic against the real car rather than against the nominal value, each sampled state
is rolled out under the HJ optimal safe control (Eq. 7, looked up every control period) on
``hjspar._core.sim.Car``; the state is labelled unsafe when the footprint leaves the track (as
many corners off as the env's out-of-bounds rule) within the horizon. The car starts at the
state's position, heading and speed with no slip, yaw rate or steering (the dataset does not
record them): a small optimism of the labels.
"""

from __future__ import annotations

import math

import numpy as np

from hjspar import vehicle
from hjspar._native import core

__all__ = ["footprint_corners_off", "perturb_states", "render_crops", "simulator_labels"]

OUT_OF_BOUNDS_CORNERS = 2  # L2R: 2 or more footprint corners off the drivable area


def footprint_corners_off(track: object, states: np.ndarray) -> np.ndarray:
    """(N,) corners of the 3.0 m x 1.68 m footprint off track for states (N, 4) [x, y, v, psi]."""
    half_l, half_w = vehicle.FOOTPRINT_LENGTH / 2, vehicle.FOOTPRINT_WIDTH / 2
    offsets = np.array([[half_l, half_w], [half_l, -half_w], [-half_l, half_w], [-half_l, -half_w]])
    c, s = np.cos(states[:, 3]), np.sin(states[:, 3])
    x = states[:, None, 0] + c[:, None] * offsets[:, 0] - s[:, None] * offsets[:, 1]
    y = states[:, None, 1] + s[:, None] * offsets[:, 0] + c[:, None] * offsets[:, 1]
    corners = np.stack([x, y], axis=-1).reshape(-1, 2)
    distance = np.asarray(track.signed_distance(corners)).reshape(len(states), 4)  # type: ignore[attr-defined]
    return np.sum(distance < 0, axis=1)


def perturb_states(
    states: np.ndarray,
    rng: np.random.Generator,
    extra_speed: tuple[float, float] = (0.0, 20.0),
    heading_sd: float = 0.25,
    lateral_sd: float = 2.0,
) -> np.ndarray:
    """States moved off a (safe) dataset's distribution: faster by U(extra_speed) m/s, turned by
    N(0, heading_sd) rad, shifted sideways by N(0, lateral_sd) m. A SafeRandom dataset holds
    almost only safe states; these give the simulator labels both classes."""
    out = np.array(states, dtype=np.float64, copy=True)
    n = len(out)
    shift = rng.normal(0.0, lateral_sd, n)
    out[:, 0] -= np.sin(out[:, 3]) * shift
    out[:, 1] += np.cos(out[:, 3]) * shift
    out[:, 2] += rng.uniform(*extra_speed, n)
    out[:, 3] = np.remainder(out[:, 3] + rng.normal(0.0, heading_sd, n) + np.pi, 2 * np.pi) - np.pi
    return out


def render_crops(env: object, states: np.ndarray) -> np.ndarray:
    """SPAR crops (N, 42, 144, 3) of the env's front camera at states (N, 4): what the car would
    see there (``env`` a ``RacingEnv`` of the circuit, for its scene and camera)."""
    from hjspar.data import spar_crop

    camera = core.sim.Camera(env.camera_options)  # type: ignore[attr-defined]
    frames = np.stack([camera.render(env.scene, x, y, psi) for x, y, _, psi in states])  # type: ignore[attr-defined]
    return spar_crop(frames)


def simulator_labels(
    states: np.ndarray, value: object, horizon_s: float = 5.0, dynamics: str = "dynamic"
) -> np.ndarray:
    """(N,) bool: True where the HJ safe controller fails to keep the car on track from the state.

    Args:
        states: (N, 4) true states [x, y, v, psi].
        value: the circuit's ``TrackValue`` (its safe control and its track).
        horizon_s: simulated seconds per rollout (5 s stops the car from 80 m/s at 16 m/s^2).
        dynamics: ``"dynamic"`` (the true car) or ``"kinematic"`` (the nominal model: a check).
    """
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != 4:
        raise ValueError(f"states: expected shape (N, 4), got {states.shape}")
    track = value.track  # type: ignore[attr-defined]
    cars = [core.sim.Car(dynamics) for _ in range(len(states))]
    for car, (x, y, v, psi) in zip(cars, states, strict=True):
        car.reset(x, y, psi, v)
    failed = footprint_corners_off(track, states) >= OUT_OF_BOUNDS_CORNERS
    current = states.copy()
    for _ in range(max(1, math.ceil(horizon_s / vehicle.CONTROL_PERIOD))):
        active = np.flatnonzero(~failed)
        if len(active) == 0:
            break
        controls = value.optimal_control(current[active])  # type: ignore[attr-defined]
        for i, (steer, accel) in zip(active, controls, strict=True):
            cars[i].step(float(steer), float(accel))
            st = cars[i].state
            current[i] = (st.x, st.y, st.speed, st.psi)
        failed[active] |= footprint_corners_off(track, current[active]) >= OUT_OF_BOUNDS_CORNERS
    return failed
