"""A linear Kalman filter for one coordinate axis of a moving point, batched over any leading dims.

Model (per axis, independent axes): the state x = (p, v) is position (m) and velocity (m/s) with
the constant-velocity (white-acceleration) dynamics

    x_{t+h} = F(h) x_t + n,   F(h) = [[1, h], [0, 1]],
    Q(h) = q [[h^3/3, h^2/2], [h^2/2, h]]   (q: acceleration noise spectral density, m^2/s^3),

and measurements z = H x + e with e ~ N(0, R): H = [[1, 0]] for a position fix, H = I_2 for a
position fix and a velocity estimate (a GNSS receiver's Doppler velocity). Shapes: x [..., 2],
P [..., 2, 2], z [..., m], H [m, 2], R [..., m, m] (or broadcastable). Equations: Bar-Shalom, Li and
Kirubarajan, *Estimation with Applications to Tracking and Navigation* (2001), sections 5.2 and 6.2.
"""

from __future__ import annotations

import torch

__all__ = ["constant_velocity", "kalman_predict", "kalman_update", "predict_position", "steady_state_gain"]


def constant_velocity(h: float, q: float, *, dtype=torch.float64, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """(F [2, 2], Q [2, 2]) of the constant-velocity model over ``h`` seconds with acceleration noise
    spectral density ``q`` (m^2/s^3)."""
    if not h >= 0:
        raise ValueError(f"h must be >= 0 seconds, got {h!r}")
    if not q >= 0:
        raise ValueError(f"q must be >= 0 m^2/s^3, got {q!r}")
    F = torch.tensor([[1.0, h], [0.0, 1.0]], dtype=dtype, device=device)
    Q = q * torch.tensor([[h ** 3 / 3.0, h ** 2 / 2.0], [h ** 2 / 2.0, h]], dtype=dtype, device=device)
    return F, Q


def kalman_predict(x: torch.Tensor, P: torch.Tensor, F: torch.Tensor, Q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Time update: x <- F x, P <- F P F^T + Q. x [..., n], P [..., n, n], F and Q [n, n]."""
    x = torch.einsum("ij,...j->...i", F, x)
    P = F @ P @ F.transpose(-1, -2) + Q
    return x, P


def kalman_update(x: torch.Tensor, P: torch.Tensor, z: torch.Tensor, H: torch.Tensor,
                  R: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Measurement update with z [..., m] = H x + e, e ~ N(0, R). Returns (x, P, gain K [..., n, m]).

    Joseph form for P (stays symmetric positive semi-definite in float32)."""
    Ht = H.transpose(-1, -2)
    S = H @ P @ Ht + R                                   # innovation covariance [..., m, m]
    K = torch.linalg.solve(S, H @ P).transpose(-1, -2)   # P H^T S^-1 (S and P symmetric)
    innov = z - torch.einsum("ij,...j->...i", H, x)
    x = x + torch.einsum("...ij,...j->...i", K, innov)
    eye = torch.eye(P.shape[-1], dtype=P.dtype, device=P.device)
    A = eye - K @ H
    P = A @ P @ A.transpose(-1, -2) + K @ R @ K.transpose(-1, -2)
    return x, P, K


def predict_position(x: torch.Tensor, P: torch.Tensor, horizon: torch.Tensor,
                     q: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean (m) and variance (m^2) of the position ``horizon`` seconds ahead under the model.

    x [..., 2], P [..., 2, 2], horizon [K] (s, >= 0) -> (mean [..., K], variance [..., K]):
    p + v h and P_pp + 2 h P_pv + h^2 P_vv + q h^3 / 3."""
    h = horizon.to(x.dtype)
    p, v = x[..., :1], x[..., 1:2]
    mean = p + v * h
    var = P[..., 0:1, 0] + 2 * h * P[..., 0:1, 1] + h * h * P[..., 1:2, 1] + q * h ** 3 / 3.0
    return mean, var


def steady_state_gain(F: torch.Tensor, H: torch.Tensor, Q: torch.Tensor, R: torch.Tensor,
                      iters: int = 10_000, tol: float = 1e-12) -> tuple[torch.Tensor, torch.Tensor]:
    """(K_inf [n, m], P_inf [n, n]): the filter's gain and predicted covariance after the Riccati
    recursion P <- F (P - P H^T (H P H^T + R)^-1 H P) F^T + Q has converged (``tol`` on max |dP|)."""
    n = F.shape[-1]
    P = torch.eye(n, dtype=F.dtype, device=F.device)
    for _ in range(int(iters)):
        S = H @ P @ H.T + R
        K = P @ H.T @ torch.linalg.inv(S)
        P_new = F @ (P - K @ H @ P) @ F.T + Q
        if float((P_new - P).abs().max()) < tol:
            P = P_new
            break
        P = P_new
    S = H @ P @ H.T + R
    return P @ H.T @ torch.linalg.inv(S), P
