import numpy as np
import pytest

from hjspar import vehicle


def test_action_scaling_is_piecewise_and_inverts() -> None:
    normalised = np.array([[1.0, 1.0], [-1.0, -1.0], [0.5, -0.25], [0.0, 0.0]])
    physical = vehicle.scale_action(normalised)
    np.testing.assert_allclose(physical[0], [vehicle.MAX_STEER, vehicle.ACCEL_MAX])
    np.testing.assert_allclose(physical[1], [-vehicle.MAX_STEER, vehicle.ACCEL_MIN])
    assert physical[2, 1] == pytest.approx(0.25 * vehicle.ACCEL_MIN)  # braking scales by |min|
    np.testing.assert_allclose(vehicle.normalise_control(physical), normalised)
