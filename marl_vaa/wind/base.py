"""Base class and shared helpers of the wind models.

Conventions (see docs/wind_and_motion.md):
positions ``[B, N, 3]`` in metres (z = altitude, up), time ``t`` ``[B]`` in seconds,
wind velocity ``[B, N, 3]`` in m/s. ``direction`` (rad) is the direction the wind blows
TOWARD, measured from +x toward +y.
"""
from __future__ import annotations

import math
from typing import Sequence

import torch

__all__ = ["WindModel", "FT_PER_M", "M_PER_FT", "check_float", "check_range"]

M_PER_FT = 0.3048
FT_PER_M = 1.0 / M_PER_FT


def check_float(name: str, value, lo: float = -math.inf, hi: float = math.inf,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``float(value)``; raise ValueError naming ``name`` if it is not finite or outside the range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    bad = (not math.isfinite(v)) or v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi)
    if bad:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must be finite and in {lb}{lo}, {hi}{rb}, got {value!r}")
    return v


def check_range(name: str, rng: Sequence[float], lo: float = -math.inf, hi: float = math.inf) -> tuple[float, float]:
    """Return ``(low, high)`` as floats; raise ValueError naming ``name`` unless lo <= low <= high <= hi."""
    try:
        a, b = rng
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair, got {rng!r}") from None
    a = check_float(f"{name}[0]", a, lo, hi)
    b = check_float(f"{name}[1]", b, lo, hi)
    if b < a:
        raise ValueError(f"{name} must satisfy low <= high, got {rng!r}")
    return a, b


class WindModel:
    """Batched wind field: velocity (m/s) ``[B, N, 3]`` at UAV positions.

    Args:
        n_envs: number of environments B.
        n_uavs: number of UAVs N per environment.
        device, dtype: torch device / dtype of all state and outputs.
        speed: mean wind speed (m/s, >= 0), float or ``[B]`` tensor.
        direction: direction the wind blows toward (rad, from +x toward +y), float or ``[B]``.

    Attributes ``speed`` and ``direction`` are ``[B]`` tensors and may differ per env.
    """

    name = "base"
    #: names of the constructor keyword parameters (for docs / factory error messages)
    param_names: tuple[str, ...] = ("speed", "direction")

    def __init__(self, n_envs: int, n_uavs: int, *, device="cpu", dtype=torch.float32,
                 speed=5.0, direction=0.0):
        if int(n_envs) < 1 or int(n_uavs) < 1:
            raise ValueError(f"n_envs and n_uavs must be >= 1, got {n_envs}, {n_uavs}")
        self.n_envs = int(n_envs)
        self.n_uavs = int(n_uavs)
        self.device = torch.device(device)
        self.dtype = dtype
        self.speed = self._per_env("speed", speed, lo=0.0)
        self.direction = self._per_env("direction", direction)

    # ------------------------------------------------------------------ helpers
    def _per_env(self, name: str, value, lo: float = -math.inf, hi: float = math.inf) -> torch.Tensor:
        """Float or [B] tensor -> validated [B] tensor on self.device."""
        if isinstance(value, torch.Tensor):
            v = value.detach().to(device=self.device, dtype=self.dtype).reshape(-1)
            if v.numel() == 1:
                v = v.expand(self.n_envs).clone()
            if v.numel() != self.n_envs:
                raise ValueError(f"{name} must be a scalar or have n_envs={self.n_envs} entries, got {v.numel()}")
            if not bool(torch.isfinite(v).all()) or bool((v < lo).any()) or bool((v > hi).any()):
                raise ValueError(f"{name} must be finite and in [{lo}, {hi}]")
            return v.clone()
        v = check_float(name, value, lo, hi)
        return torch.full((self.n_envs,), v, device=self.device, dtype=self.dtype)

    def _zeros(self, *shape) -> torch.Tensor:
        return torch.zeros(*shape, device=self.device, dtype=self.dtype)

    def _mask(self, env_mask) -> torch.Tensor:
        if env_mask is None:
            return torch.ones(self.n_envs, dtype=torch.bool, device=self.device)
        m = torch.as_tensor(env_mask, device=self.device).to(torch.bool).reshape(-1)
        if m.numel() != self.n_envs:
            raise ValueError(f"env_mask must have n_envs={self.n_envs} entries, got {m.numel()}")
        return m

    def _rand(self, shape, generator: torch.Generator) -> torch.Tensor:
        """Uniform [0,1) draw from ``generator`` (on its device), moved to self.device."""
        return torch.rand(shape, generator=generator, device=generator.device,
                          dtype=self.dtype).to(self.device)

    def _randn(self, shape, generator: torch.Generator, dtype=None) -> torch.Tensor:
        """Standard normal draw from ``generator`` (on its device), moved to self.device."""
        dt = self.dtype if dtype is None else dtype
        return torch.randn(shape, generator=generator, device=generator.device, dtype=dt).to(self.device)

    def unit_along(self) -> torch.Tensor:
        """Unit vector [B, 3] along the wind direction (horizontal)."""
        d = self.direction
        z = torch.zeros_like(d)
        return torch.stack([torch.cos(d), torch.sin(d), z], dim=-1)

    def unit_across(self) -> torch.Tensor:
        """Horizontal unit vector [B, 3] 90 deg left of the wind direction."""
        d = self.direction
        z = torch.zeros_like(d)
        return torch.stack([-torch.sin(d), torch.cos(d), z], dim=-1)

    def mean_uniform(self) -> torch.Tensor:
        """Uniform mean wind ``speed * unit_along`` as [B, 1, 3] (m/s)."""
        return (self.speed[:, None] * self.unit_along())[:, None, :]

    # ------------------------------------------------------------------ API
    def set_wind(self, speed=None, direction=None, env_mask=None) -> None:
        """Overwrite mean speed (m/s) and/or direction (rad) for envs in ``env_mask`` (all if None)."""
        m = self._mask(env_mask)
        if speed is not None:
            s = self._per_env("speed", speed, lo=0.0)
            self.speed = torch.where(m, s, self.speed)
        if direction is not None:
            d = self._per_env("direction", direction)
            self.direction = torch.where(m, d, self.direction)

    def reset(self, env_mask: torch.Tensor, positions: torch.Tensor, generator: torch.Generator) -> None:
        """Start a new episode for envs where ``env_mask[b]`` is True (redraw per-episode randomness).

        Args:
            env_mask: bool ``[B]``.
            positions: UAV positions at the episode start ``[B, N, 3]`` (m).
            generator: torch.Generator on the model's device.
        """
        return None

    def __call__(self, positions: torch.Tensor, t: torch.Tensor, dt: float,
                 generator: torch.Generator) -> torch.Tensor:
        """Wind velocity (m/s) ``[B, N, 3]`` at ``positions`` ``[B, N, 3]`` (m) and time ``t`` ``[B]`` (s).

        Stochastic models return their current state and then advance it by ``dt`` seconds.
        """
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_envs={self.n_envs}, n_uavs={self.n_uavs})"
