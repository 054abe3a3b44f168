"""Driving agents, all with ``act(observation, info, deterministic=False)`` (``base.Agent``).

- ``random``: Random (uniform in L2R's exploration range) and SafeRandom (Random inside the HJ
  shield), the paper's Table 1 baselines;
- ``classical``: the pure-pursuit baseline (the paper's MPC row);
- ``sac``: soft actor-critic on frozen-VAE features (SAC, and SafeSAC inside the shield);
- ``spar``: SPAR, the paper's Algorithm 1 (performance SAC + learned safety actor-critic).
"""

from hjspar.agents.base import EXPLORATION_HIGH, EXPLORATION_LOW, Agent
from hjspar.agents.classical import PurePursuitDriver, speed_profile
from hjspar.agents.random import RandomAgent, safe_random

__all__ = [
    "EXPLORATION_HIGH",
    "EXPLORATION_LOW",
    "Agent",
    "PurePursuitDriver",
    "RandomAgent",
    "safe_random",
    "speed_profile",
]

# Learning agents (issue 6).
from hjspar.agents.sac import SAC, SACConfig  # noqa: E402
from hjspar.agents.spar import SPAR, SPARConfig  # noqa: E402

__all__ += ["SAC", "SACConfig", "SPAR", "SPARConfig"]
