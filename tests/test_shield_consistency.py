"""Solver, circuit lookup and simulator together: the HJ shield in the racing env.

With the simulator's `kinematic` car (the nominal model itself) the shield keeps a random driver
on the track; with the richer `dynamic` car and no margin it does not always: the model gap that
SPAR's learned critic exists to close.
"""

from __future__ import annotations

import gymnasium
import numpy as np

import hjspar
from hjspar import tracks


def shielded_episodes(
    value: hjspar.TrackValue, dynamics: str, margin: float, episodes: int, steps: int
) -> int:
    """Random driving (L2R's exploration range) under the shield; returns the episodes that ended
    out of bounds."""
    env = gymnasium.make(
        "hjspar/Racing-v0",
        track=str(tracks.bundled("oval")),
        dynamics=dynamics,
        camera_width=32,
        camera_height=24,
        camera_antialias=False,
        max_steps=steps,
    )
    rng = np.random.default_rng(7)
    violations = 0
    for episode in range(episodes):
        _, info = env.reset(seed=episode)
        for _ in range(steps):
            state = np.asarray(info["state"], dtype=np.float64)[None, :]
            v, _, safe = value.query(state)
            action = np.array([rng.uniform(-1, 1), rng.uniform(-0.125, 1)], dtype=np.float32)
            if v[0] < margin:
                action = safe[0].astype(np.float32)
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                violations += bool(info["violation"])
                break
    env.close()
    return violations


def test_the_shield_keeps_the_kinematic_car_on_the_track(oval_value: hjspar.TrackValue) -> None:
    # The margin covers the footprint's corners (1.7 m from the centre) and the 1 m grid.
    assert shielded_episodes(oval_value, "kinematic", margin=3.0, episodes=8, steps=600) == 0


def test_without_a_margin_the_dynamic_car_sometimes_leaves(oval_value: hjspar.TrackValue) -> None:
    assert shielded_episodes(oval_value, "dynamic", margin=0.0, episodes=8, steps=600) > 0
