"""Each UAV's constant-velocity Kalman filters over its own estimates and the swarm's shared phase centre, and
the phase error they predict at the points where the coming hold is scored (docs/model.md, "Filtered phase").

Every UAV filters its own position estimate (white noise variance sigma_w^2 per axis) and velocity estimate
(sigma_v^2), and the shared phase centre c_hat (the centroid of the estimates: variance sigma_w^2 / N; its
velocity is not measured), every axis independently (:mod:`.kalman`). From the predicted means m_i, m_c and
covariances P_i, P_c the phase error at a scoring point tau has mean mu = phase_i + k (m_i - m_c) . u0(m_c) and
variance s^2 = k^2 u0^T (P_i + P_c) u0 + k^2 sigma_b^2 (the slowly wandering receiver bias, which no filter on
the UAV's own estimates can remove).
"""

from __future__ import annotations

import math
from typing import Optional

import torch

from .kalman import constant_velocity, kalman_predict, kalman_update, predict_position

__all__ = ["DEFAULT_ACCEL_PSD", "SwarmTracker", "predicted_phase_errors", "expected_phasor"]

#: acceleration noise spectral density q (m^2/s^3) of the constant-velocity model, per motion model
DEFAULT_ACCEL_PSD = {"hold": 1.5e-3, "drift": 1e-4, "mixed": 1.5e-3}  # mixed: the larger (hold's)


def predicted_phase_errors(phases: torch.Tensor, positions: torch.Tensor, centroid: torch.Tensor,
                           bs: torch.Tensor, wavelength: float) -> tuple[torch.Tensor, torch.Tensor]:
    """delta_i = phase_i + k (r_i - c) . u0(c) and u0(c) for predicted positions.

    phases [B, N] rad, positions [B, K, N, 3] m, centroid [B, K, 3] m (the phase centre), bs [3] m
    -> (delta [B, K, N] rad, u0 [B, K, 3] unit vectors from c toward the base station)."""
    d = bs - centroid
    u0 = d / d.norm(dim=-1, keepdim=True)
    k = 2 * math.pi / wavelength
    delta = phases.unsqueeze(1) + k * torch.einsum("bknc,bkc->bkn", positions - centroid.unsqueeze(2), u0)
    return delta, u0


def expected_phasor(mu: torch.Tensor, var: torch.Tensor, point_weights: torch.Tensor) -> torch.Tensor:
    """sum_k a_k E[exp(j delta_k)] as (real, imaginary) [..., N, 2] for Gaussian delta_k ~ N(mu_k, var_k):
    mu, var [..., K, N] (rad, rad^2), ``point_weights`` a_k [K] (sum 1). E[exp(j delta)] = exp(j mu - var / 2);
    its real part is the expected cosine the Kalman rules weight by."""
    e = torch.exp(-0.5 * var)
    a = point_weights.to(e.dtype)
    return torch.stack([torch.einsum("...kn,k->...n", torch.cos(mu) * e, a),
                        torch.einsum("...kn,k->...n", torch.sin(mu) * e, a)], -1)


class SwarmTracker:
    """The per-UAV and phase-centre filters of a batch of swarms (float64 state, any device).

    Args:
        q: acceleration noise spectral density (m^2/s^3) of the constant-velocity model.
        sigma_w: white noise std of a position estimate per axis (m; floored at 1e-4).
        sigma_v: white noise std of a velocity estimate per axis (m/s; floored at 1e-3).
        sigma_b: std of the slowly wandering position bias per axis (m): added to every predicted phase's
            variance, not filtered.
        dt: seconds between two updates.
    """

    def __init__(self, q: float, sigma_w: float, sigma_v: float, sigma_b: float, dt: float):
        if not (isinstance(q, (int, float)) and math.isfinite(q) and q >= 0):
            raise ValueError(f"q must be a finite number >= 0 m^2/s^3, got {q!r}")
        self.q, self.sigma_b, self.dt = float(q), float(sigma_b), float(dt)
        self.r_w, self.r_v = max(float(sigma_w), 1e-4) ** 2, max(float(sigma_v), 1e-3) ** 2
        self.x = self.P = self.xc = self.Pc = None

    def start(self, pos: torch.Tensor, vel: torch.Tensor, mask: torch.Tensor) -> None:
        """Start the filters of the envs in ``mask`` [B] bool from this measurement (position [B, N, 3] m,
        velocity [B, N, 3] m/s); the other envs keep theirs. The centre's velocity is unknown (1e2 m^2/s^2)."""
        pos, vel = pos.double(), vel.double()
        B, N = pos.shape[:2]
        dev = pos.device
        if self.x is None or self.x.shape[:2] != (B, N):  # nothing to keep
            mask = torch.ones(B, dtype=torch.bool, device=dev)
            self.x = torch.zeros(B, N, 3, 2, dtype=torch.float64, device=dev)
            self.P = torch.zeros(B, N, 3, 2, 2, dtype=torch.float64, device=dev)
            self.xc = torch.zeros(B, 3, 2, dtype=torch.float64, device=dev)
            self.Pc = torch.zeros(B, 3, 2, 2, dtype=torch.float64, device=dev)
        mask = mask.to(torch.bool).to(dev)
        c = pos.mean(1)
        P0 = torch.diag_embed(torch.tensor([self.r_w, self.r_v], dtype=torch.float64, device=dev)).expand(B, N, 3, 2, 2)
        Pc0 = torch.diag(torch.tensor([self.r_w / N, 1e2], dtype=torch.float64, device=dev)).expand(B, 3, 2, 2)
        self.x = torch.where(mask[:, None, None, None], torch.stack([pos, vel], -1), self.x)
        self.P = torch.where(mask[:, None, None, None, None], P0, self.P)
        self.xc = torch.where(mask[:, None, None], torch.stack([c, torch.zeros_like(c)], -1), self.xc)
        self.Pc = torch.where(mask[:, None, None, None], Pc0, self.Pc)

    def update(self, pos: torch.Tensor, vel: torch.Tensor, new: Optional[torch.Tensor] = None) -> None:
        """One filter step (predict dt, then update) with this instant's estimates: position [B, N, 3] (m) and
        velocity [B, N, 3] (m/s); ``new`` [B] bool: envs whose episode starts here (:meth:`start` instead; all
        at the first call or when B or N changes; None: none)."""
        B, N = pos.shape[:2]
        dev = pos.device
        if self.x is None or self.x.shape[:2] != (B, N):
            self.start(pos, vel, torch.ones(B, dtype=torch.bool, device=dev))
            return
        eye = torch.eye(2, dtype=torch.float64, device=dev)
        R = torch.diag(torch.tensor([self.r_w, self.r_v], dtype=torch.float64, device=dev))
        R_c = torch.tensor([[self.r_w / N]], dtype=torch.float64, device=dev)
        z = torch.stack([pos.double(), vel.double()], -1)                 # [B, N, 3, 2]
        F, Q = constant_velocity(self.dt, self.q, device=dev)
        self.x, self.P = kalman_predict(self.x, self.P, F, Q)
        self.x, self.P, _ = kalman_update(self.x, self.P, z, eye, R)
        self.xc, self.Pc = kalman_predict(self.xc, self.Pc, F, Q / N)
        self.xc, self.Pc, _ = kalman_update(self.xc, self.Pc, z[..., 0].mean(1).unsqueeze(-1), eye[:1], R_c)
        if new is not None:
            self.start(pos, vel, new)

    def phase_moments(self, phases: torch.Tensor, bs: torch.Tensor, wavelength: float,
                      horizons: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, s^2) [B, K, N] (rad, rad^2) of each UAV's phase error ``horizons`` [K] seconds after the last
        update. ``phases`` [B, N] rad, ``bs`` [3] m. The variance's part common to every UAV (the centre's and
        the bias's) is taken relative to its value at the first horizon: it scales all weights alike, which D
        and M do not see, and a large one (a new episode's unknown centre velocity) would otherwise underflow
        every exp(-s^2 / 2) to 0."""
        if self.x is None:
            raise RuntimeError("SwarmTracker.phase_moments before the first update")
        h = horizons.to(torch.float64).to(self.x.device)
        m_i, v_i = predict_position(self.x, self.P, h, self.q)          # [B, N, 3, K]
        m_c, v_c = predict_position(self.xc, self.Pc, h, self.q / self.x.shape[1])  # [B, 3, K]
        delta, u0 = predicted_phase_errors(phases.double(), m_i.permute(0, 3, 1, 2), m_c.permute(0, 2, 1),
                                           bs.double(), wavelength)  # [B, K, N], [B, K, 3]
        k = 2 * math.pi / wavelength
        common = k * k * (torch.einsum("bkc,bck->bk", u0 * u0, v_c) + self.sigma_b * self.sigma_b)  # [B, K]
        var = k * k * torch.einsum("bkc,bnck->bkn", u0 * u0, v_i) + (common - common[:, :1]).unsqueeze(-1)
        return delta, var
