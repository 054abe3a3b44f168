"""Gymnasium wrappers: the HJ safety shield and Safety-Gymnasium's 6-tuple step API.

- ``SafetyShield(env, value, margin=4.2)``: least-restrictive HJ shield (the paper's SafeRandom
  and SafeSAC); ``VectorSafetyShield`` for the vectorised env.
- ``SafetyGymnasiumAdapter(env)``: ``step`` returns ``(obs, reward, cost, terminated, truncated,
  info)`` for Safety-Gymnasium and OmniSafe users.
"""

from hjspar.wrappers.safety_gymnasium import SafetyGymnasiumAdapter
from hjspar.wrappers.shield import SafetyShield, VectorSafetyShield, resolve_value

__all__ = ["SafetyGymnasiumAdapter", "SafetyShield", "VectorSafetyShield", "resolve_value"]
