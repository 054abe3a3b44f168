"""Driving agents. ``classical``: the pure-pursuit baseline (the paper's MPC row)."""

from hjspar.agents.classical import PurePursuitDriver, speed_profile

__all__ = ["PurePursuitDriver", "speed_profile"]
