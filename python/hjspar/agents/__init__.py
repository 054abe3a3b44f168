"""Driving agents, all with ``act(observation, info, deterministic=False)`` (``base.Agent``).

- ``random``: Random (uniform in L2R's exploration range) and SafeRandom (Random inside the HJ
  shield), the paper's Table 1 baselines;
- ``classical``: the pure-pursuit baseline (the paper's MPC row);
- ``sac``: soft actor-critic on frozen-VAE features (SAC, and SafeSAC inside the shield);
- ``spar``: SPAR, the paper's Algorithm 1 (performance SAC + learned safety actor-critic);
- ``saclag``: SAC-Lagrangian, the CMDP baseline (SAC + a cost critic + a Lagrange multiplier).
"""

from typing import Any

from hjspar.agents.base import EXPLORATION_HIGH, EXPLORATION_LOW, Agent
from hjspar.agents.classical import PurePursuitDriver, speed_profile
from hjspar.agents.random import RandomAgent, safe_random

__all__ = [
    "EXPLORATION_HIGH",
    "EXPLORATION_LOW",
    "SAC",
    "SACConfig",
    "SACLag",
    "SACLagConfig",
    "SPAR",
    "SPARConfig",
    "Agent",
    "PurePursuitDriver",
    "RandomAgent",
    "safe_random",
    "speed_profile",
]

# The learning agents need torch: imported on first use, so that `import hjspar` (the solver,
# the env, the shield) does not pay for it.
_LEARNERS = {
    "SAC": "sac",
    "SACConfig": "sac",
    "SACLag": "saclag",
    "SACLagConfig": "saclag",
    "SPAR": "spar",
    "SPARConfig": "spar",
}


def __getattr__(name: str) -> Any:
    if name in _LEARNERS:
        import importlib

        return getattr(importlib.import_module(f"hjspar.agents.{_LEARNERS[name]}"), name)
    raise AttributeError(f"module 'hjspar.agents' has no attribute {name!r}")
