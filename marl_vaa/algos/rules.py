"""Hand-made decentralised policies that use the same information as a learner's local row.

Every UAV i decides from what it legitimately has: its own position and velocity estimates, its
calibrated phase phase_i, the base-station position, the swarm's shared phase centre c_hat (the
centroid of the estimates, which every UAV already receives and can track over time), the shared
phasor (cos psi_hat, sin psi_hat, magnitude) where the swarm shares it, and the timing of the hold
(when the beam will be scored). Policies (equations in docs/policies.md):

- ``consensus_rule``: w_i = max(0, cos(delta_hat_i - psi_hat)).
- ``velocity_rule``: the phase rule on delta_i predicted to the middle of the hold from the own
  position and velocity estimates and the shared centre's velocity (a one-step difference); no filter.
- ``kalman_rule``: per-UAV constant-velocity Kalman filters (own position + velocity estimates; the
  shared centre), predicting delta_i at the points where the hold is scored with its variance s^2 and
  choosing w_i = max(0, sum_k a_k E[cos delta_i(tau_k)]) (a_k: the score's trapezoid weights),
  E[cos] = cos(mu) exp(-s^2 / 2) for a Gaussian phase.
- ``kalman_consensus_rule``: the same rotated by psi_hat, E[cos(delta_i - psi_hat)].
"""

from __future__ import annotations

import math
import warnings
from typing import Optional

import torch

from ..estimation import constant_velocity, kalman_predict, kalman_update, predict_position
from .policies import Policy

__all__ = ["consensus_weights", "expected_cos_weights", "predicted_phase_errors", "hold_horizons",
           "hold_point_weights", "ConsensusRulePolicy",
           "VelocityRulePolicy", "KalmanRulePolicy", "KalmanConsensusRulePolicy", "DEFAULT_ACCEL_PSD"]

#: acceleration noise spectral density q (m^2/s^3) of the constant-velocity model, per motion model
DEFAULT_ACCEL_PSD = {"hold": 1.5e-3, "drift": 1e-4, "mixed": 1.5e-3}  # mixed: the larger (hold's)


# ---------------------------------------------------------------------- pure functions
def consensus_weights(delta: torch.Tensor, psi: torch.Tensor) -> torch.Tensor:
    """w_i = max(0, cos(delta_i - psi)): delta [..., N] rad, psi [...] rad -> weights [..., N]."""
    return torch.cos(delta - psi.unsqueeze(-1)).clamp_min(0.0)


def expected_cos_weights(mu: torch.Tensor, var: torch.Tensor, psi: Optional[torch.Tensor] = None,
                         point_weights: Optional[torch.Tensor] = None) -> torch.Tensor:
    """w_i = max(0, sum_k a_k E[cos(delta_ik - psi)]) for Gaussian delta_ik ~ N(mu_ik, var_ik).

    mu, var [..., K, N] (rad, rad^2) at the K scoring points, psi [...] rad or None (0), ``point_weights``
    a_k [K] summing to 1 (None: 1/K) -> [..., N]. E[cos(delta - psi)] = cos(mu - psi) exp(-var / 2)."""
    if psi is not None:
        mu = mu - psi[..., None, None]
    e = torch.cos(mu) * torch.exp(-0.5 * var)
    if point_weights is None:
        return e.mean(-2).clamp_min(0.0)
    return torch.einsum("...kn,k->...n", e, point_weights.to(e.dtype)).clamp_min(0.0)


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


# ---------------------------------------------------------------------- what a UAV has
def hold_horizons(core) -> torch.Tensor:
    """Seconds from the instant of the estimates to each point where the coming step scores the beam [K]
    (``core.hold_offsets()`` plus the observation delay)."""
    return core.hold_offsets() + core.config.obs_delay_steps * core.config.dt


def hold_point_weights(core) -> torch.Tensor:
    """Weights [K] (sum 1) of those points in the step's score: the trapezoid rule over the K + 1 points of
    ``beam_timing: interval`` (physics.beam.hold_mean), 1 for a single point."""
    n = core.hold_offsets().shape[0]
    a = torch.ones(n, device=core.device, dtype=torch.float64)
    if n > 1:
        a[0] = a[-1] = 0.5
    return a / a.sum()


def own_estimates(core) -> tuple[torch.Tensor, torch.Tensor]:
    """(position estimates [B, N, 3] m, velocity estimates [B, N, 3] m/s) each UAV acts on."""
    return core.position_estimates(), core.velocity_estimates()


def shared_psi(core) -> torch.Tensor:
    """psi_hat [B, N] rad: each UAV's consensus value of the phase of the swarm's mean phasor of the
    estimated phase errors (the same in every row with ``consensus_rounds: null``)."""
    ph = core.shared_phasor()  # [B, N, 3]: cos, sin, magnitude
    return torch.atan2(ph[..., 1], ph[..., 0])


def warn_unless_shared(policy, core) -> None:
    """Warn (once per policy object) that the swarm does not share its mean phasor (``shared`` is not
    ``phasor``): then no UAV has psi_hat, and the policy's result is what it would reach with sharing."""
    if core.config.shared != "phasor" and not getattr(policy, "_warned_unshared", False):
        policy._warned_unshared = True
        warnings.warn(f"{policy.name} reads the swarm's shared mean phasor, which shared={core.config.shared!r} "
                      f"does not give the UAVs: its result is what they would reach with shared: phasor",
                      RuntimeWarning, stacklevel=3)


# ---------------------------------------------------------------------- policies
class ConsensusRulePolicy(Policy):
    """w_i = max(0, cos(delta_hat_i - psi_hat_i)): the phase rule rotated by the common phase of the
    swarm's mean phasor (psi_hat_i is UAV i's own consensus value; with exact averaging the same for all)."""

    name = "consensus_rule"
    decentralised = True

    def act(self, obs, state, core, starts):
        warn_unless_shared(self, core)
        return torch.cos(core.phase_error_estimates() - shared_psi(core)).clamp_min(0.0).to(core.dtype)


class _CentroidMemory:
    """The shared phase centre c_hat of the previous decision, per env (for a one-step velocity)."""

    def __init__(self):
        self.prev: Optional[torch.Tensor] = None

    def velocity(self, c: torch.Tensor, starts: torch.Tensor, dt: float) -> torch.Tensor:
        """(c - c_prev) / dt (m/s) [B, 3]; zero where there is no previous value (episode start)."""
        if self.prev is None or self.prev.shape != c.shape:
            v = torch.zeros_like(c)
        else:
            v = torch.where(starts.to(torch.bool).to(c.device)[:, None], torch.zeros_like(c), (c - self.prev) / dt)
        self.prev = c.clone()
        return v


class VelocityRulePolicy(Policy):
    """Phase rule on delta_i predicted to the middle of the hold: r_i = r_hat_i + v_hat_i h, c = c_hat + v_c h,
    h = the mean of the hold's scoring offsets (plus the observation delay), v_c the one-step difference of the
    shared phase centre. No filter: the estimates' noise goes straight into the prediction."""

    name = "velocity_rule"
    decentralised = True

    def reset(self, n_envs, device="cpu"):
        super().reset(n_envs, device)
        self.centre = _CentroidMemory()

    def act(self, obs, state, core, starts):
        pos, vel = own_estimates(core)
        c = pos.mean(1)
        v_c = self.centre.velocity(c, starts, core.config.dt)
        h = (hold_horizons(core).double() * hold_point_weights(core)).sum().to(pos.dtype)  # the middle of the hold
        delta, _ = predicted_phase_errors(core.phases, (pos + vel * h).unsqueeze(1), (c + v_c * h).unsqueeze(1),
                                          core.bs, core.config.wavelength)
        return torch.cos(delta[:, 0]).clamp_min(0.0).to(core.dtype)


class KalmanRulePolicy(Policy):
    """Per-UAV constant-velocity Kalman filters predicting delta_i over the hold (see the module docstring).

    Each UAV filters its own position estimate (white noise variance sigma_w^2 per axis) and velocity estimate
    (sigma_v^2), and the shared phase centre (sigma_w^2 / N; its velocity is not measured), every axis
    independently, with acceleration noise ``q`` (m^2/s^3; default per motion model, DEFAULT_ACCEL_PSD). The
    predicted phase at a scoring point has mean mu = phase_i + k (m_i - m_c) . u0(m_c) and variance
    s^2 = k^2 u0^T (P_i + P_c) u0 + k^2 sigma_b^2 (the slowly wandering receiver bias, which no filter on the
    UAV's own estimates can remove)."""

    name = "kalman_rule"
    decentralised = True
    consensus = False

    def __init__(self, q: Optional[float] = None):
        if q is not None and not (isinstance(q, (int, float)) and math.isfinite(q) and q >= 0):
            raise ValueError(f"q must be a finite number >= 0 m^2/s^3, got {q!r}")
        self.q = q

    def reset(self, n_envs, device="cpu"):
        super().reset(n_envs, device)
        self.x = self.P = self.xc = self.Pc = None

    @staticmethod
    def _noise(core) -> tuple[float, float, float]:
        """(sigma_w, sigma_b, sigma_v): the receiver's white and bias position noise (m) and velocity noise (m/s)
        per axis, from its specification (the config)."""
        cfg = core.config
        return float(cfg.position_noise), float(cfg.position_bias_sigma), float(cfg.velocity_noise)

    def act(self, obs, state, core, starts):
        cfg = core.config
        q = DEFAULT_ACCEL_PSD.get(cfg.motion, 0.05) if self.q is None else float(self.q)
        pos, vel = own_estimates(core)
        pos, vel = pos.double(), vel.double()
        B, N = pos.shape[:2]
        sw, sb, sv = self._noise(core)
        dev = pos.device
        eye = torch.eye(2, dtype=torch.float64, device=dev)
        H_c = eye[:1]
        r_w, r_v = max(sw, 1e-4) ** 2, max(sv, 1e-3) ** 2
        R = torch.diag(torch.tensor([r_w, r_v], dtype=torch.float64, device=dev))
        R_c = torch.tensor([[r_w / N]], dtype=torch.float64, device=dev)
        z = torch.stack([pos, vel], -1)                 # [B, N, 3, 2]
        c = pos.mean(1)                                 # [B, 3]
        new = starts.to(torch.bool).to(dev)
        if self.x is None or self.x.shape[:2] != (B, N):
            new = torch.ones(B, dtype=torch.bool, device=dev)
            self.x, self.P = z.clone(), torch.zeros(B, N, 3, 2, 2, dtype=torch.float64, device=dev)
            self.xc, self.Pc = torch.zeros(B, 3, 2, dtype=torch.float64, device=dev), \
                torch.zeros(B, 3, 2, 2, dtype=torch.float64, device=dev)
        F, Q = constant_velocity(cfg.dt, q, device=dev)
        x, P = kalman_predict(self.x, self.P, F, Q)
        x, P, _ = kalman_update(x, P, z, eye, R)
        xc, Pc = kalman_predict(self.xc, self.Pc, F, Q / N)
        xc, Pc, _ = kalman_update(xc, Pc, c.unsqueeze(-1), H_c, R_c)
        # a new episode starts from its first measurement (the centre's velocity unknown: 1e2 m^2/s^2)
        x0, P0 = z, torch.diag_embed(torch.tensor([r_w, r_v], dtype=torch.float64, device=dev)).expand(B, N, 3, 2, 2)
        xc0 = torch.stack([c, torch.zeros_like(c)], -1)
        Pc0 = torch.diag(torch.tensor([r_w / N, 1e2], dtype=torch.float64, device=dev)).expand(B, 3, 2, 2)
        self.x = torch.where(new[:, None, None, None], x0, x)
        self.P = torch.where(new[:, None, None, None, None], P0, P)
        self.xc = torch.where(new[:, None, None], xc0, xc)
        self.Pc = torch.where(new[:, None, None, None], Pc0, Pc)
        h = hold_horizons(core).to(torch.float64).to(dev)   # [K]
        m_i, v_i = predict_position(self.x, self.P, h, q)   # [B, N, 3, K]
        m_c, v_c = predict_position(self.xc, self.Pc, h, q / N)  # [B, 3, K]
        delta, u0 = predicted_phase_errors(core.phases.double(), m_i.permute(0, 3, 1, 2), m_c.permute(0, 2, 1),
                                           core.bs.double(), cfg.wavelength)  # [B, K, N], [B, K, 3]
        k = 2 * math.pi / cfg.wavelength
        common = k * k * (torch.einsum("bkc,bck->bk", u0 * u0, v_c) + sb * sb)  # [B, K]: the same for every UAV
        # a factor common to every UAV scales all weights alike, which D and M do not see; divide out its value at
        # the first point so that a large common variance (a new episode's unknown centre velocity) cannot
        # underflow every weight to 0
        var = k * k * torch.einsum("bkc,bnck->bkn", u0 * u0, v_i) + (common - common[:, :1]).unsqueeze(-1)
        if self.consensus:  # each UAV rotates by its own consensus value psi_hat_i [B, N]
            warn_unless_shared(self, core)
            delta = delta - shared_psi(core).double().unsqueeze(1)
        return expected_cos_weights(delta, var, point_weights=hold_point_weights(core)).to(core.dtype)


class KalmanConsensusRulePolicy(KalmanRulePolicy):
    """``kalman_rule`` rotated by the shared common phase: w_i = max(0, mean_k E[cos(delta_i(tau_k) - psi_hat_i)])."""

    name = "kalman_consensus_rule"
    consensus = True


RULE_POLICIES = {p.name: p for p in (ConsensusRulePolicy, VelocityRulePolicy, KalmanRulePolicy,
                                     KalmanConsensusRulePolicy)}
