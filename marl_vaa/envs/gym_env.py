"""Gymnasium face: the centralised single-agent env ``marl_vaa/VAACentralised-v0``.

Observation = the global state, action = Box(0, 1, (N,)) of all weights (or MultiDiscrete in the
discrete action mode). One SwarmCore with B = 1 underneath.
"""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np
import torch

from ..config import EnvConfig, check_seed, load_env_config
from ..core import SwarmCore
from .actions import vector_action
from .info import metrics_info
from .spaces import centralised_action_space, state_space
from .threads import DEFAULT_THREADS, check_threads, scoped_threads


class VAACentralisedEnv(gym.Env):
    """One central controller setting every UAV's weight from the global state (the paper's setting)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, config: Optional[EnvConfig] = None, render_mode: Optional[str] = None,
                 preset: Optional[str] = "paper-8", num_threads: Optional[int] = DEFAULT_THREADS, **overrides):
        self.num_threads = check_threads(num_threads)  # torch intra-op threads while stepping (envs.threads)
        if config is None:
            config = load_env_config(preset, **overrides)
        elif overrides:
            config = config.replace("keyword overrides", **overrides)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = config
        self.render_mode = render_mode
        self.core = SwarmCore(config, n_envs=1)
        self.observation_space = state_space(self.core.state_dim)
        self.action_space = centralised_action_space(config)

    def _obs(self) -> np.ndarray:
        return self.core.state()[0].detach().cpu().numpy().astype(np.float32)

    @scoped_threads
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """New episode; returns (state, info)."""
        check_seed(seed)  # (Gymnasium's own check raises its own error type)
        super().reset(seed=seed)
        if seed is None and not hasattr(self, "_seeded"):
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self._seeded = True
        self.core.reset(seed=seed)
        return self._obs(), metrics_info(self.core, truncated=False)

    @scoped_threads
    def step(self, action):
        """All N weights at once; returns (state, reward, terminated, truncated, info)."""
        if not getattr(self, "_seeded", False):
            raise RuntimeError("call reset() before step()")
        a = vector_action(action, (self.config.n_uavs,))
        reward, truncated = self.core.step(torch.tensor(a[None], dtype=self.core.dtype, device=self.core.device))
        trunc = bool(truncated[0])
        return self._obs(), float(reward[0]), False, trunc, metrics_info(self.core, truncated=trunc)

    def render(self):
        """rgb_array frame, or None without a render mode."""
        if self.render_mode is None:
            return None
        from .render import render_rgb

        return render_rgb(self.core)
