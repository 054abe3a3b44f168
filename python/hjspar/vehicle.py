"""Car constants shared by the nominal HJ model and the simulator (defined once, in C++:
``cpp/track/include/hjspar/vehicle.hpp``), and L2R's action scaling."""

from __future__ import annotations

import numpy as np

from hjspar._native import core

WHEELBASE: float = core.vehicle.wheelbase
MAX_STEER: float = core.vehicle.max_steer
ACCEL_MIN: float = core.vehicle.accel_min
ACCEL_MAX: float = core.vehicle.accel_max
FOOTPRINT_LENGTH: float = core.vehicle.footprint_length
FOOTPRINT_WIDTH: float = core.vehicle.footprint_width
CONTROL_PERIOD: float = core.vehicle.control_period


def scale_action(action: np.ndarray) -> np.ndarray:
    """Normalised [steer, accel] in [-1, 1]^2 -> [front wheel angle rad, accel m/s^2]."""
    a = np.asarray(action, dtype=np.float64)
    steer = a[..., 0] * MAX_STEER
    accel = np.where(a[..., 1] >= 0, a[..., 1] * ACCEL_MAX, -a[..., 1] * ACCEL_MIN)
    return np.stack([steer, accel], axis=-1)


def normalise_control(control: np.ndarray) -> np.ndarray:
    """[front wheel angle rad, accel m/s^2] -> normalised [steer, accel] (inverts scale_action)."""
    c = np.asarray(control, dtype=np.float64)
    steer = c[..., 0] / MAX_STEER
    accel = np.where(c[..., 1] >= 0, c[..., 1] / ACCEL_MAX, -c[..., 1] / ACCEL_MIN)
    return np.stack([steer, accel], axis=-1)
