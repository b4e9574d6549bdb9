"""Batched multi-agent vector env for training: tensors in, tensors out, auto-reset.

``SwarmVectorEnv(config, num_envs)`` wraps one SwarmCore. ``step(weights [B, N])`` returns
observations [B, N, obs_dim], global states [B, state_dim], the shared reward [B], terminated and
truncated [B] (bool) and an info dict of tensors with the keys of ``marl_vaa.envs.info.INFO_KEYS``
plus ``final_obs`` / ``final_state`` and ``agent_rewards`` [B, N] (each UAV's reward of the step,
``EnvConfig.agent_reward``; zeros at reset), the same keys at reset and on every step. Envs that finish are
reset at once; their last observation and state are in ``info["final_obs"]`` / ``info["final_state"]``
(rows where ``truncated``; other rows equal the returned obs and state), so a learner can bootstrap
the value at a time-limit truncation.
"""

from __future__ import annotations

from typing import Optional

import torch

from ..config import EnvConfig, load_env_config
from ..core import SwarmCore
from .actions import batch_actions
from .info import METRIC_KEYS, metrics_info_batch  # noqa: F401


class SwarmVectorEnv:
    """B swarms stepped together on the core's device."""

    def __init__(self, config: Optional[EnvConfig] = None, num_envs: int = 16, seed: Optional[int] = None,
                 device=None, **overrides):
        if config is None:
            config = load_env_config(overrides.pop("preset", "paper-8"), **overrides)
        elif overrides:
            config = load_env_config(config, **overrides)
        self.num_envs = int(num_envs)
        self.core = SwarmCore(config, n_envs=self.num_envs, seed=seed, device=device)
        self.n_agents = config.n_uavs
        self.obs_dim = self.core.obs_dim
        self.state_dim = self.core.state_dim
        self.device = self.core.device
        self._reset_done = False

    @property
    def config(self) -> EnvConfig:
        """The scenario the core steps (one copy, the core's; also in envs pickled before this was a property)."""
        return self.core.config

    def set_sidelobe_weight(self, w: float) -> None:
        """Set M's weight w in the reward (``EnvConfig.sidelobe_weight``, linear factor on M_dB or the exponent
        of M_lin) from the next step on: a training schedule's hook; nothing else about the scenario changes."""
        self.core.set_sidelobe_weight(w)

    def reset(self, seed: Optional[int] = None) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """Reset every env. Returns (obs [B, N, D], state [B, S], info)."""
        self.core.reset(seed=seed)
        self._reset_done = True
        obs = self.core.observe()
        state = self.core.state(obs)
        info = metrics_info_batch(self.core, torch.zeros(self.num_envs, dtype=torch.bool, device=self.device))
        info["final_obs"], info["final_state"] = obs.clone(), state.clone()
        info["agent_rewards"] = torch.zeros(self.num_envs, self.n_agents, device=self.device, dtype=self.core.dtype)
        return obs, state, info

    def step(self, actions: torch.Tensor):
        """Step all envs with ``actions`` [B, N]; auto-reset finished ones.

        Returns (obs, state, reward [B], terminated [B], truncated [B], info).
        """
        if not getattr(self, "_reset_done", True):  # (checkpoints written before this flag existed: reset)
            raise RuntimeError("call reset() before step()")
        reward, truncated = self.core.step(batch_actions(actions, (self.num_envs, self.n_agents)))
        terminated = torch.zeros_like(truncated)
        info = metrics_info_batch(self.core, truncated & ~terminated)
        info["agent_rewards"] = self.core.agent_rewards  # [B, N]: each UAV's reward (EnvConfig.agent_reward)
        obs = self.core.observe()
        state = self.core.state(obs)
        info["final_obs"], info["final_state"] = obs, state
        if bool(truncated.any()):
            self.core.reset(truncated)
            obs = self.core.observe()
            state = self.core.state(obs)
        else:
            obs, state = obs.clone(), state.clone()
        return obs, state, reward, terminated, truncated, info
