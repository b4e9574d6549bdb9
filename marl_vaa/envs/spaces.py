"""The Gymnasium spaces of every face, built in one place from an EnvConfig and the core's sizes.

- a UAV's local observation and the global state: unbounded float32 Boxes;
- one UAV's action (PettingZoo): ``Box(0, 1, (1,))`` weight, or ``Discrete(n_levels)`` in the discrete
  action mode (weight = level / (n_levels - 1));
- all N weights at once (Gymnasium face, SB3 centralised baselines): ``Box(0, 1, (N,))`` or
  ``MultiDiscrete([n_levels] * N)``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ..config import EnvConfig

__all__ = ["local_observation_space", "state_space", "agent_action_space", "centralised_action_space"]


def local_observation_space(obs_dim: int) -> spaces.Box:
    """One UAV's local observation: float32 Box of ``obs_dim`` features (docs/model.md lists them)."""
    return spaces.Box(-np.inf, np.inf, (int(obs_dim),), np.float32)


def state_space(state_dim: int) -> spaces.Box:
    """The global state (centralised critic / controller): float32 Box of ``state_dim`` features."""
    return spaces.Box(-np.inf, np.inf, (int(state_dim),), np.float32)


def agent_action_space(config: EnvConfig) -> spaces.Space:
    """One UAV's action: its weight in [0, 1], or a level in the discrete action mode."""
    if config.action_mode == "discrete":
        return spaces.Discrete(config.n_levels)
    return spaces.Box(0.0, 1.0, (1,), np.float32)


def centralised_action_space(config: EnvConfig) -> spaces.Space:
    """All N weights in [0, 1] at once, or N levels in the discrete action mode."""
    if config.action_mode == "discrete":
        return spaces.MultiDiscrete([config.n_levels] * config.n_uavs)
    return spaces.Box(0.0, 1.0, (config.n_uavs,), np.float32)
