"""Best amplitudes with fixed phases (the amplitude oracle) and the local phase rule.

With phases fixed and only amplitudes w in [0, 1] free, D(w) = |b^T w|^2 / (w^T Q w) where the
element fields at the target are exp(j delta_i), Q_ij = S_ij cos(phase_i - phase_j) and S the sinc
coupling matrix. Since |sum w_i exp(j delta_i)| = max_psi sum w_i cos(delta_i - psi), and D is
invariant to scaling w, D_max = max_psi max_{w >= 0} (b_psi^T w)^2 / (w^T Q w),
b_psi = cos(delta - psi). For each psi the inner problem is the convex non-negative QP
min_{w >= 0} 1/2 w^T Q w - b^T w, whose solution w* gives D = b^T w* (KKT). We solve it by
projected gradient (Q is close to the identity: |S_ij| <= 1/(k d_min) = 0.03 at 0.5 m), and
search psi on a grid refined three times. With S = I this reduces to w_i = max(0, cos(delta_i - psi)),
D = sum max(0, cos(delta_i - psi))^2 (docs/model.md, section 4).
"""

from __future__ import annotations

import math

import torch

from ._backend import as_tensor, complex_dtype, numpy_in_numpy_out
from .array import coupling_matrix, directivity, phase_errors

__all__ = ["amplitude_oracle", "phase_rule_weights"]


def phase_rule_weights(delta):
    """Local rule w_i = max(0, cos delta_i) from each element's own phase error (rad)."""
    if isinstance(delta, torch.Tensor):
        return torch.clamp(torch.cos(delta), min=0.0)
    import numpy as np

    return np.maximum(0.0, np.cos(delta))


def _nnqp(Q: torch.Tensor, b: torch.Tensor, iters: int) -> torch.Tensor:
    """min_{w >= 0} 1/2 w^T Q w - b^T w, batched: Q (..., N, N), b (..., M, N) -> w (..., M, N)."""
    lmax = Q.abs().sum(-1).amax(-1)  # Gershgorin bound on the largest eigenvalue, (...)
    eta = (1.0 / lmax)[..., None, None]
    w = b.clamp_min(0.0)
    for _ in range(iters):
        grad = torch.matmul(w, Q) - b  # Q symmetric
        w = (w - eta * grad).clamp_min(0.0)
    return w


@numpy_in_numpy_out
def amplitude_oracle(positions, phases, direction, wavelength: float, n_psi: int = 48, iters: int = 60):
    """Best amplitudes for directivity with the phases held fixed.

    positions (..., N, 3) m, phases (..., N) rad, direction (..., 3) unit vector -> (weights in
    [0, 1] (..., N) with max 1, linear sphere directivity D (...)). Exact coupling through the
    non-negative QP above (``iters`` projected-gradient steps, ``n_psi`` grid points for the
    reference phase psi, refined three times around the best). This is the upper bound of what
    amplitude-only control can reach at that instant.
    """
    phases = as_tensor(phases, like=positions)
    u0 = as_tensor(direction, like=positions)
    delta = phase_errors(positions, phases, u0, wavelength)  # (..., N)
    S = coupling_matrix(positions, wavelength)
    Q = S * torch.cos(phases.unsqueeze(-1) - phases.unsqueeze(-2))

    def solve(psi):  # psi (..., M)
        b = torch.cos(delta.unsqueeze(-2) - psi.unsqueeze(-1))  # (..., M, N)
        w = _nnqp(Q, b, iters)
        return w, (b * w).sum(-1)

    batch = delta.shape[:-1]
    grid = torch.arange(n_psi, dtype=positions.dtype, device=positions.device) * (2 * math.pi / n_psi)
    psi = grid.expand(*batch, n_psi)
    width = 2 * math.pi / n_psi
    for _ in range(3):
        w, d = solve(psi)
        best = d.argmax(-1, keepdim=True)
        centre = torch.gather(psi, -1, best)
        offs = torch.linspace(-width, width, 9, dtype=positions.dtype, device=positions.device)
        psi = centre + offs
        width = width / 4
    w, d = solve(psi)
    best = d.argmax(-1, keepdim=True)
    w = torch.gather(w, -2, best.unsqueeze(-1).expand(*batch, 1, w.shape[-1])).squeeze(-2)
    w = w / w.amax(-1, keepdim=True).clamp_min(1e-30)
    a = torch.polar(w, phases).to(complex_dtype(positions.dtype))
    return w, directivity(positions, a, u0, wavelength)
