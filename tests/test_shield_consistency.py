"""Solver, circuit lookup and simulator together: SafeRandom (the HJ shield) in the racing env.

With the simulator's `kinematic` car (the nominal model itself) the shield keeps a random driver
on the track; with the richer `dynamic` car and no margin it does not always: the model gap that
SPAR's learned critic exists to close.
"""

from __future__ import annotations

import gymnasium

import hjspar
from hjspar.agents import safe_random


def safe_random_violations(
    value: hjspar.TrackValue, dynamics: str, margin: float, episodes: int, steps: int
) -> int:
    """SafeRandom episodes on the oval in training mode (random spawns); returns how many ended
    out of bounds."""
    env = gymnasium.make(
        "hjspar/Racing-v0",
        track="oval",
        dynamics=dynamics,
        camera_width=32,
        camera_height=24,
        camera_antialias=False,
        max_steps=steps,
    )
    shielded, agent = safe_random(env, value, margin, seed=7)
    violations = 0
    for episode in range(episodes):
        obs, info = shielded.reset(seed=episode)
        while True:
            obs, _, terminated, truncated, info = shielded.step(agent.act(obs, info))
            if terminated or truncated:
                violations += bool(info["violation"])
                break
    shielded.close()
    return violations


def test_the_shield_keeps_the_kinematic_car_on_the_track(oval_value: hjspar.TrackValue) -> None:
    # The margin covers the footprint's corners (1.7 m from the centre) and the 1 m grid.
    assert safe_random_violations(oval_value, "kinematic", margin=3.0, episodes=8, steps=600) == 0


def test_without_a_margin_the_dynamic_car_sometimes_leaves(oval_value: hjspar.TrackValue) -> None:
    assert safe_random_violations(oval_value, "dynamic", margin=0.0, episodes=8, steps=600) > 0
