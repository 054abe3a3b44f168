"""One forward-Euler step of each upwind scheme against a direct NumPy transcription of the formulas.

The solver evaluates one-sided derivatives per interface and carries interfaces from line to line;
this checks the result node by node against the textbook per-node formulas (Osher & Fedkiw,
"Level Set Methods", ch. 3), with the global Lax-Friedrichs Hamiltonian of the Dubins car, on
random values so that every stencil choice and weight is exercised.
"""

from __future__ import annotations

import numpy as np
import pytest

import hjspar

SPEED, TURN_RATE = 1.3, 0.7


def pad_axis(v: np.ndarray, axis: int, width: int, periodic: bool) -> np.ndarray:
    """v with `width` ghost nodes on both ends of `axis`: wrapped, or linearly extrapolated."""
    if periodic:
        return np.concatenate([np.take(v, range(-width, 0), axis), v, np.take(v, range(width), axis)], axis)
    n = v.shape[axis]
    first, second = np.take(v, [0], axis), np.take(v, [1], axis)
    last, before_last = np.take(v, [n - 1], axis), np.take(v, [n - 2], axis)
    below = [first + m * (first - second) for m in range(width, 0, -1)]
    above = [last + m * (last - before_last) for m in range(1, width + 1)]
    return np.concatenate([*below, v, *above], axis)


def differences(v: np.ndarray, axis: int, width: int, periodic: bool, dx: float) -> list[np.ndarray]:
    """The 2 width first differences (v[i + j] - v[i + j - 1]) / dx, j = 1 - width .. width, at every i."""
    p = pad_axis(v, axis, width, periodic)
    n = v.shape[axis]
    node = [np.take(p, range(width + j, width + j + n), axis) for j in range(-width, width + 1)]
    return [(node[k + 1] - node[k]) / dx for k in range(2 * width)]


def weno5(v1: np.ndarray, v2: np.ndarray, v3: np.ndarray, v4: np.ndarray, v5: np.ndarray) -> np.ndarray:
    phi = (v1 / 3 - 7 * v2 / 6 + 11 * v3 / 6, -v2 / 6 + 5 * v3 / 6 + v4 / 3, v3 / 3 + 5 * v4 / 6 - v5 / 6)
    s = (
        13 / 12 * (v1 - 2 * v2 + v3) ** 2 + 0.25 * (v1 - 4 * v2 + 3 * v3) ** 2,
        13 / 12 * (v2 - 2 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2,
        13 / 12 * (v3 - 2 * v4 + v5) ** 2 + 0.25 * (3 * v3 - 4 * v4 + v5) ** 2,
    )
    eps = 1e-6 * np.max([v1**2, v2**2, v3**2, v4**2, v5**2], axis=0) + 1e-20
    alpha = [c / (sk + eps) ** 2 for c, sk in zip((0.1, 0.6, 0.3), s, strict=True)]
    return sum(a * p for a, p in zip(alpha, phi, strict=True)) / sum(alpha)


def weno3(d1: np.ndarray, d2: np.ndarray, d3: np.ndarray) -> np.ndarray:
    eps = 1e-6 * np.max([d1**2, d2**2, d3**2], axis=0) + 1e-18
    a0 = (1 / 3) / ((d2 - d1) ** 2 + eps) ** 2
    a1 = (2 / 3) / ((d3 - d2) ** 2 + eps) ** 2
    return (a0 * (-0.5 * d1 + 1.5 * d2) + a1 * 0.5 * (d2 + d3)) / (a0 + a1)


def min_abs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.where(np.abs(a) <= np.abs(b), a, b)


def one_sided(
    scheme: str, v: np.ndarray, axis: int, periodic: bool, dx: float
) -> tuple[np.ndarray, np.ndarray]:
    """(D-, D+) along `axis` at every node."""
    if scheme == "first_order":
        d = differences(v, axis, 1, periodic, dx)  # d[0]: v[i] - v[i-1], d[1]: v[i+1] - v[i]
        return d[0], d[1]
    if scheme == "eno2":
        d = differences(v, axis, 2, periodic, dx)  # v[i-2..i+2]: d[0..3]
        curv = [(d[k + 1] - d[k]) * dx for k in range(3)]  # second differences at i-1, i, i+1 (value units)
        return d[1] + 0.5 * min_abs(curv[0], curv[1]) / dx, d[2] - 0.5 * min_abs(curv[1], curv[2]) / dx
    if scheme == "weno3":
        d = differences(v, axis, 2, periodic, dx)
        return weno3(d[0], d[1], d[2]), weno3(d[3], d[2], d[1])
    d = differences(v, axis, 3, periodic, dx)  # v[i-3..i+3]: d[0..5]
    return weno5(d[0], d[1], d[2], d[3], d[4]), weno5(d[5], d[4], d[3], d[2], d[1])


def euler_step_reference(scheme: str, grid: hjspar.Grid, v: np.ndarray, dt: float) -> np.ndarray:
    """V + dt (H(x, (D- + D+) / 2) + sum_k alpha_k (D+ - D-) / 2) for the Dubins car, global LF."""
    pairs = [one_sided(scheme, v, k, grid.periodic[k], grid.spacing[k]) for k in range(3)]
    mean = [0.5 * (m + p) for m, p in pairs]
    half = [0.5 * (p - m) for m, p in pairs]
    theta = grid.states()[..., 2]
    c, s = np.cos(theta), np.sin(theta)
    h = SPEED * (c * mean[0] + s * mean[1]) + TURN_RATE * np.abs(mean[2])
    alpha = (np.abs(SPEED * c), np.abs(SPEED * s), TURN_RATE)
    return v + dt * (h + sum(a * hk for a, hk in zip(alpha, half, strict=True)))


@pytest.mark.parametrize("scheme", ["first_order", "eno2", "weno3", "weno5"])
def test_one_euler_step_matches_the_per_node_formulas(scheme: str) -> None:
    # 12 headings: the last axis is padded to 16 lanes; x and y are extrapolated at their edges.
    grid = hjspar.Grid([-3, -2, -np.pi], [3, 2.5, np.pi], [19, 14, 12], periodic_dims=(2,))
    rng = np.random.default_rng(7)
    states = grid.states()
    l = np.hypot(states[..., 0], states[..., 1]) - 1 + 0.3 * rng.standard_normal(grid.shape)
    settings = hjspar.SolverSettings(
        upwind_scheme=scheme, time_integrator_order=1, dissipation="global", avoid="none", dtype="float64"
    )
    dt = 1e-3  # below the CFL step, so the solve is exactly one step of this length
    value = hjspar.solve(settings, hjspar.dynamics.DubinsCar(SPEED, TURN_RATE), grid, l, horizon=dt)
    assert value.info.steps == 1
    expected = euler_step_reference(scheme, grid, l, dt)
    np.testing.assert_allclose(value.values, expected, rtol=0, atol=1e-12)
