"""Batched multi-agent vector env for training: tensors in, tensors out, auto-reset.

``SwarmVectorEnv(config, num_envs)`` wraps one SwarmCore. ``step(weights [B, N])`` returns
observations [B, N, obs_dim], global states [B, state_dim], the shared reward [B], terminated and
truncated [B] (bool) and an info dict of tensors. Envs that finish are reset at once; their last
observation and state are in ``info["final_obs"]`` / ``info["final_state"]`` (rows where
``truncated``), so a learner can bootstrap the value at a time-limit truncation.
"""

from __future__ import annotations

from typing import Optional

import torch

from ..config import EnvConfig, load_env_config
from ..core import SwarmCore

METRIC_KEYS = ("D_dB", "M_dB", "oracle_D_dB", "static_D_dB", "separation_violations", "penalty", "D_decision_dB",
               "M_decision_dB")


class SwarmVectorEnv:
    """B swarms stepped together on the core's device."""

    def __init__(self, config: Optional[EnvConfig] = None, num_envs: int = 16, seed: Optional[int] = None,
                 device=None, **overrides):
        if config is None:
            config = load_env_config(overrides.pop("preset", "paper-8"), **overrides)
        elif overrides:
            config = load_env_config(config, **overrides)
        self.config = config
        self.num_envs = int(num_envs)
        self.core = SwarmCore(config, n_envs=self.num_envs, seed=seed, device=device)
        self.n_agents = config.n_uavs
        self.obs_dim = self.core.obs_dim
        self.state_dim = self.core.state_dim
        self.device = self.core.device

    def reset(self, seed: Optional[int] = None) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """Reset every env. Returns (obs [B, N, D], state [B, S], info)."""
        self.core.reset(seed=seed)
        return self.core.observe(), self.core.state(), self._info()

    def _info(self) -> dict:
        m = self.core.metrics
        return {k: getattr(m, k) for k in METRIC_KEYS}

    def step(self, actions: torch.Tensor):
        """Step all envs with ``actions`` [B, N]; auto-reset finished ones.

        Returns (obs, state, reward [B], terminated [B], truncated [B], info).
        """
        reward, truncated = self.core.step(actions)
        info = self._info()
        terminated = torch.zeros_like(truncated)
        if bool(truncated.any()):
            info["final_obs"] = self.core.observe()
            info["final_state"] = self.core.state()
            self.core.reset(truncated)
        return self.core.observe(), self.core.state(), reward, terminated, truncated, info
