"""PettingZoo faces: ``SwarmParallelEnv`` (ParallelEnv) and its AEC form, over one SwarmCore (B = 1)."""

from __future__ import annotations

import functools
from typing import Optional

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from ..config import EnvConfig, load_env_config
from ..core import SwarmCore
from .actions import agent_action
from .info import INFO_KEYS, metrics_info  # noqa: F401  (INFO_KEYS: the keys of every info dict)
from .spaces import agent_action_space, local_observation_space, state_space
from .threads import DEFAULT_THREADS, check_threads, scoped_threads


class SwarmParallelEnv(ParallelEnv):
    """N UAV agents ``uav_0..uav_{N-1}``, each choosing its own excitation weight in [0, 1].

    All agents share the swarm's reward (``agent_reward: shared``, the default), or each gets its difference
    reward (``agent_reward: difference``: the swarm's reward minus D_dB without that UAV). ``state()`` gives the
    global state for a centralised critic.
    Build it with ``marl_vaa.parallel_env(preset="paper-8", **overrides)``. ``num_threads``: torch
    intra-op threads while it resets and steps (1; None leaves torch's setting; see envs.threads).
    """

    metadata = {"name": "marl_vaa_v0", "render_modes": ["rgb_array"], "is_parallelizable": True, "render_fps": 2}

    def __init__(self, config: Optional[EnvConfig] = None, render_mode: Optional[str] = None, seed: Optional[int] = None,
                 num_threads: Optional[int] = DEFAULT_THREADS):
        self.num_threads = check_threads(num_threads)
        self.config = config if config is not None else load_env_config("paper-8")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.core = SwarmCore(self.config, n_envs=1, seed=seed)
        self.possible_agents = [f"uav_{i}" for i in range(self.config.n_uavs)]
        self.agents: list[str] = []
        self.max_cycles = self.config.max_cycles
        self.state_space = state_space(self.core.state_dim)
        self._reset_done = False
        self._ended_truncated = False  # the last episode ended at the time limit (see envs.info)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Space:
        """Box of the local observation (see docs/model.md for the features)."""
        return local_observation_space(self.core.obs_dim)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Space:
        """Box(0, 1, (1,)) weight, or Discrete(n_levels) in the discrete action mode."""
        return agent_action_space(self.config)

    def _obs(self) -> dict:
        obs = self.core.observe()[0].detach().cpu().numpy().astype(np.float32)
        return {a: obs[i] for i, a in enumerate(self.possible_agents) if a in self.agents}

    @scoped_threads
    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        """New episode; ``seed`` makes it reproducible. Returns (observations, infos)."""
        self.core.reset(seed=seed)
        ended, self._ended_truncated = self._ended_truncated, False
        self.agents = list(self.possible_agents)
        self._reset_done = True
        info = metrics_info(self.core, truncated=ended)
        return self._obs(), {a: dict(info) for a in self.agents}

    @scoped_threads
    def step(self, actions: dict):
        """One 0.5 s control period. Returns (observations, rewards, terminations, truncations, infos)."""
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("episode is over: call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}} for {self.possible_agents[0]}.."
                             f"{self.possible_agents[-1]}, got {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing actions for agent(s) {missing}")
        extra = [a for a in actions if a not in self.possible_agents]
        if extra:
            raise ValueError(f"unknown agent(s) {extra}; agents are {self.possible_agents[0]}..{self.possible_agents[-1]}")
        values = [agent_action(a, actions[a], self.config.action_mode, self.config.n_levels)
                  for a in self.possible_agents]
        act = torch.tensor([values], dtype=self.core.dtype, device=self.core.device)
        _, truncated = self.core.step(act)
        r = self.core.agent_rewards[0].tolist()  # the swarm's reward, or each UAV's (EnvConfig.agent_reward)
        trunc = bool(truncated[0])
        info = metrics_info(self.core, truncated=trunc)  # same keys every step; True here only at the limit
        obs = self._obs()
        rewards = {a: r[i] for i, a in enumerate(self.agents)}
        terminations = {a: False for a in self.agents}
        truncations = {a: trunc for a in self.agents}
        infos = {a: dict(info) for a in self.agents}
        if trunc:
            self.agents = []
            self._ended_truncated = True
        return obs, rewards, terminations, truncations, infos

    @scoped_threads
    def state(self) -> np.ndarray:
        """Global state vector (float32), shape ``state_space.shape``."""
        if not self._reset_done:
            raise RuntimeError("call reset() before state()")
        return self.core.state()[0].detach().cpu().numpy().astype(np.float32)

    def render(self):
        """rgb_array frame (H, W, 3) uint8, or None without a render mode."""
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        from .render import render_rgb

        return render_rgb(self.core)

    def close(self):
        """Nothing to release."""


def parallel_env(config: Optional[EnvConfig] = None, *, preset: Optional[str] = "paper-8", render_mode=None,
                 seed: Optional[int] = None, config_path=None, num_threads: Optional[int] = DEFAULT_THREADS,
                 **overrides) -> SwarmParallelEnv:
    """PettingZoo ParallelEnv from a preset and keyword overrides (``marl_vaa.parallel_env(wind="dryden")``)."""
    if config is None:
        config = load_env_config(preset, path=config_path, **overrides)
    elif overrides:
        config = config.replace("keyword overrides", **overrides)
    return SwarmParallelEnv(config, render_mode=render_mode, seed=seed, num_threads=num_threads)


def env(config: Optional[EnvConfig] = None, **kwargs):
    """PettingZoo AEC form of :func:`parallel_env`."""
    return parallel_to_aec(parallel_env(config, **kwargs))
