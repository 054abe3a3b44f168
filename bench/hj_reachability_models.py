"""The benchmark's models written for hj_reachability, the same as hjspar's built-in ones.

hj_reachability's solver needs control-affine dynamics x' = f(x) + G(x) u + G_d(x) d. The models
maximise the value with their control; the Dubins car has no disturbance (a zero-width box with a
zero Jacobian), the kinematic car optionally hjspar's (d_a, d_psi, w) box, and Air3D (the
pursuit-evasion problem) is hj_reachability's own ``hj.systems.Air3d``. Its Lax-Friedrichs bound
|f| + |G| max|u| + |G_d| max|d| per state then equals hjspar's ``dissipation="global"`` bound for
these models, so the two solvers integrate the same scheme. Imported only by hj_reachability
code: it needs jax.
"""

from __future__ import annotations

import math

import hj_reachability as hj
import jax.numpy as jnp


def _no_disturbance() -> hj.sets.Box:
    return hj.sets.Box(jnp.zeros(1), jnp.zeros(1))


class DubinsCar(hj.ControlAndDisturbanceAffineDynamics):
    """x' = s cos(theta), y' = s sin(theta), theta' = w with |w| <= max_turn_rate."""

    def __init__(self, speed: float, max_turn_rate: float) -> None:
        self.speed = speed
        turn = hj.sets.Box(jnp.array([-max_turn_rate]), jnp.array([max_turn_rate]))
        super().__init__("max", "min", turn, _no_disturbance())

    def open_loop_dynamics(self, state: jnp.ndarray, time: float) -> jnp.ndarray:
        theta = state[2]
        return jnp.array([self.speed * jnp.cos(theta), self.speed * jnp.sin(theta), 0.0])

    def control_jacobian(self, state: jnp.ndarray, time: float) -> jnp.ndarray:
        return jnp.array([[0.0], [0.0], [1.0]])

    def disturbance_jacobian(self, state: jnp.ndarray, time: float) -> jnp.ndarray:
        return jnp.zeros((3, 1))


class KinematicCar(hj.ControlAndDisturbanceAffineDynamics):
    """The SPAR paper's Eq. 7 car in control-affine form: controls (a, tan(delta)).

    x' = v cos(psi), y' = v sin(psi), v' = a, psi' = v u2 / L with u2 = tan(delta) in
    [tan(delta_min), tan(delta_max)]: tan is monotonic, so this is hjspar's KinematicCar (without
    speed bounds) exactly. ``disturbance`` is hjspar's box of (d_a, d_psi, w) as (lo, hi), entering
    v', psi' and (w, a lateral velocity) x' and y'.
    """

    def __init__(
        self,
        wheelbase: float,
        accel_bounds: tuple[float, float],
        steer_bounds: tuple[float, float],
        disturbance: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
    ) -> None:
        self.wheelbase = wheelbase
        self.disturbed = disturbance is not None
        controls = hj.sets.Box(
            jnp.array([accel_bounds[0], math.tan(steer_bounds[0])]),
            jnp.array([accel_bounds[1], math.tan(steer_bounds[1])]),
        )
        box = hj.sets.Box(jnp.array(disturbance[0]), jnp.array(disturbance[1])) if disturbance else None
        super().__init__("max", "min", controls, box or _no_disturbance())

    def open_loop_dynamics(self, state: jnp.ndarray, time: float) -> jnp.ndarray:
        _, _, v, psi = state
        return jnp.array([v * jnp.cos(psi), v * jnp.sin(psi), 0.0, 0.0])

    def control_jacobian(self, state: jnp.ndarray, time: float) -> jnp.ndarray:
        v = state[2]
        return jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, v / self.wheelbase]])

    def disturbance_jacobian(self, state: jnp.ndarray, time: float) -> jnp.ndarray:
        if not self.disturbed:
            return jnp.zeros((4, 1))
        psi = state[3]
        return jnp.array(
            [[0.0, 0.0, -jnp.sin(psi)], [0.0, 0.0, jnp.cos(psi)], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        )


Air3d = hj.systems.Air3d  # evader (control, maximises) against pursuer (disturbance), speeds 5, rates 1
