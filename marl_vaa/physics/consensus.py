"""Average consensus over the swarm's communication graph (batched torch).

UAVs closer than ``comm_range`` metres are neighbours. Each round every UAV replaces its value by a
weighted average of its own and its neighbours' values with the Metropolis-Hastings weights

    W_ij = 1 / (1 + max(d_i, d_j))  for neighbours j of i,   W_ii = 1 - sum_{j != i} W_ij,

(d_i: the degree of UAV i). W is symmetric and doubly stochastic, so on a connected graph the values
converge to the exact mean, and the error after R rounds shrinks like lambda_2^R, lambda_2 the
second-largest eigenvalue modulus of W (Xiao and Boyd, "Fast linear iterations for distributed
averaging", 2004). On a disconnected graph each component converges to its own mean.
Shapes: positions [B, N, 3] (m), values [B, N, C].
"""

from __future__ import annotations

from typing import Optional

import torch

__all__ = ["comm_graph", "metropolis_weights", "average_consensus", "second_eigenvalue", "is_connected"]


def comm_graph(positions: torch.Tensor, comm_range: float) -> torch.Tensor:
    """Adjacency [B, N, N] bool (no self loops): UAVs i != j with |r_i - r_j| <= ``comm_range`` (m)."""
    d = torch.cdist(positions, positions)
    n = positions.shape[-2]
    eye = torch.eye(n, dtype=torch.bool, device=positions.device)
    return (d <= float(comm_range)) & ~eye


def metropolis_weights(adjacency: torch.Tensor, dtype=torch.float32) -> torch.Tensor:
    """Metropolis-Hastings consensus matrix W [B, N, N] (symmetric, rows sum to 1) of an adjacency [B, N, N]."""
    a = adjacency.to(dtype)
    deg = a.sum(-1)  # [B, N]
    w = a / (1.0 + torch.maximum(deg.unsqueeze(-1), deg.unsqueeze(-2)))
    return w + torch.diag_embed(1.0 - w.sum(-1))


def is_connected(adjacency: torch.Tensor) -> torch.Tensor:
    """[B] bool: whether each graph [B, N, N] is connected (reachability from UAV 0 by repeated squaring)."""
    n = adjacency.shape[-1]
    reach = adjacency | torch.eye(n, dtype=torch.bool, device=adjacency.device)
    r = reach.to(torch.float32)
    steps = 1
    while steps < n:
        r = (torch.bmm(r, r) > 0).to(torch.float32)
        steps *= 2
    return (r[:, 0] > 0).all(-1)


def average_consensus(values: torch.Tensor, weights: Optional[torch.Tensor], rounds: Optional[int]) -> torch.Tensor:
    """Each UAV's estimate [B, N, C] of the swarm mean of ``values`` [B, N, C] after ``rounds`` rounds
    x <- W x with the consensus matrix ``weights`` [B, N, N]; ``rounds=None``: the exact mean (no graph
    needed, ``weights`` may be None)."""
    if rounds is None:
        return values.mean(-2, keepdim=True).expand_as(values)
    if int(rounds) < 0:
        raise ValueError(f"rounds must be None (exact mean) or an integer >= 0, got {rounds!r}")
    x = values
    for _ in range(int(rounds)):
        x = torch.bmm(weights, x)
    return x


def second_eigenvalue(weights: torch.Tensor) -> torch.Tensor:
    """lambda_2 [B]: the largest eigenvalue modulus of a symmetric consensus matrix W [B, N, N] other than the
    one for the consensus direction, i.e. the spectral radius of W - 11^T / N (the per-round error factor)."""
    n = weights.shape[-1]
    j = torch.full_like(weights, 1.0 / n)
    ev = torch.linalg.eigvalsh(weights - j)
    return ev.abs().amax(-1)
