"""Estimation-noise processes (batched torch): the first-order Gauss-Markov bias of a receiver's estimate.

A first-order Gauss-Markov (Ornstein-Uhlenbeck) process db = -b / tau dt + sigma sqrt(2 / tau) dW has the
stationary std ``sigma`` and the autocorrelation E[b(t) b(t + s)] = sigma^2 exp(-|s| / tau); sampled every
dt seconds it is exactly the AR(1) recursion below (docs/model.md, section 7).
"""

from __future__ import annotations

import math

import torch

__all__ = ["gauss_markov_step"]


def gauss_markov_step(bias: torch.Tensor, sigma, tau: float, dt: float, generator: torch.Generator) -> torch.Tensor:
    """One exact step of a first-order Gauss-Markov process with stationary std ``sigma`` and correlation time
    ``tau`` (s): b' = a b + sigma sqrt(1 - a^2) n, a = exp(-dt / tau), n ~ N(0, 1) of ``bias``'s shape."""
    a = math.exp(-float(dt) / float(tau))
    n = torch.randn(bias.shape, generator=generator, device=bias.device, dtype=bias.dtype)
    return a * bias + sigma * math.sqrt(1.0 - a * a) * n
