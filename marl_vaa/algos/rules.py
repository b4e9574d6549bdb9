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

from ..estimation import DEFAULT_ACCEL_PSD, SwarmTracker, expected_phasor, predicted_phase_errors  # noqa: F401
from .policies import Policy

__all__ = ["consensus_weights", "expected_cos_weights", "predicted_phase_errors", "hold_horizons",
           "hold_point_weights", "ConsensusRulePolicy",
           "VelocityRulePolicy", "KalmanRulePolicy", "KalmanConsensusRulePolicy", "DEFAULT_ACCEL_PSD"]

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
    if point_weights is None:
        return (torch.cos(mu) * torch.exp(-0.5 * var)).mean(-2).clamp_min(0.0)
    return expected_phasor(mu, var, point_weights)[..., 0].clamp_min(0.0)  # the real part


# ---------------------------------------------------------------------- what a UAV has
def hold_horizons(core) -> torch.Tensor:
    """Seconds from the instant of the estimates to each point where the coming step scores the beam [K]
    (``core.hold_offsets()`` plus the observation delay; :meth:`SwarmCore.hold_horizons`)."""
    return core.hold_horizons()


def hold_point_weights(core) -> torch.Tensor:
    """Weights [K] (sum 1, float64) of those points in the step's score: the trapezoid rule over the K + 1 points
    of ``beam_timing: interval``, 1 for a single point (:meth:`SwarmCore.hold_point_weights`)."""
    return core.hold_point_weights()


def own_estimates(core) -> tuple[torch.Tensor, torch.Tensor]:
    """(position estimates [B, N, 3] m, velocity estimates [B, N, 3] m/s) each UAV acts on."""
    return core.position_estimates(), core.velocity_estimates()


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
        return torch.cos(core.phase_error_estimates() - core.shared_phase()).clamp_min(0.0).to(core.dtype)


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

    Each UAV filters its own position and velocity estimates and the shared phase centre
    (:class:`~marl_vaa.estimation.SwarmTracker`, with the receiver's noise from the config), with acceleration
    noise ``q`` (m^2/s^3; default per motion model, DEFAULT_ACCEL_PSD); the predicted phase at a scoring point
    has mean mu = phase_i + k (m_i - m_c) . u0(m_c) and variance s^2 = k^2 u0^T (P_i + P_c) u0 + k^2 sigma_b^2."""

    name = "kalman_rule"
    decentralised = True
    consensus = False

    def __init__(self, q: Optional[float] = None):
        if q is not None and not (isinstance(q, (int, float)) and math.isfinite(q) and q >= 0):
            raise ValueError(f"q must be a finite number >= 0 m^2/s^3, got {q!r}")
        self.q = q

    def reset(self, n_envs, device="cpu"):
        super().reset(n_envs, device)
        self.tracker = self.tracker_params = None

    def act(self, obs, state, core, starts):
        cfg = core.config
        params = core.tracker_params(self.q)
        if self.tracker is None or self.tracker_params != params:  # the first call, or another receiver
            self.tracker, self.tracker_params = SwarmTracker(*params), params
        pos, vel = own_estimates(core)
        self.tracker.update(pos, vel, starts)
        delta, var = self.tracker.phase_moments(core.phases, core.bs, cfg.wavelength, hold_horizons(core))
        if self.consensus:  # each UAV rotates by its own consensus value psi_hat_i [B, N]
            warn_unless_shared(self, core)
            delta = delta - core.shared_phase().double().unsqueeze(1)
        return expected_cos_weights(delta, var, point_weights=hold_point_weights(core)).to(core.dtype)


class KalmanConsensusRulePolicy(KalmanRulePolicy):
    """``kalman_rule`` rotated by the shared common phase: w_i = max(0, mean_k E[cos(delta_i(tau_k) - psi_hat_i)])."""

    name = "kalman_consensus_rule"
    consensus = True


RULE_POLICIES = {p.name: p for p in (ConsensusRulePolicy, VelocityRulePolicy, KalmanRulePolicy,
                                     KalmanConsensusRulePolicy)}
