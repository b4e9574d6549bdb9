"""Clairvoyant references: what a policy could reach if it knew the true positions over the coming hold.

They are ceilings, not policies a swarm could run: each reads the true positions at the K points where
the held weights will be scored (:func:`scoring_path`: the decision instant and the hold's sub-steps from
``core.peek_hold_positions()``, which does not advance the core; the decision instant alone with
``beam_timing: decision``). delta_ik is UAV i's true phase error at point k (centroid phase centre) and
a_k the point's weight in the step's score (trapezoid rule, ``rules.hold_point_weights``). Equations in
docs/policies.md.

- ``clairvoyant_local``: w_i = max(0, sum_k a_k cos delta_ik): the ceiling of a policy that uses no
  other UAV's information.
- ``clairvoyant_consensus``: w_i = max(0, sum_k a_k cos(delta_ik - psi)), psi the phase of the
  hold-mean phasor sum_k a_k sum_i exp(j delta_ik): the ceiling with one shared number.
- ``clairvoyant``: the maximiser of the hold-mean D over w in [0, 1]^N (projected Adam from the two
  rules above and the decision-instant oracle; the best of the starts and the iterates by the exact
  hold-mean D): the ceiling no causal policy reaches.
"""

from __future__ import annotations

import math

from typing import Optional

import torch

from ..physics.array import hold_phase_errors, hold_phasor
from .policies import Policy
from .rules import hold_point_weights

__all__ = ["hold_phase_errors", "local_ceiling_weights", "consensus_ceiling_weights", "interval_optimum",
           "ClairvoyantLocalPolicy", "ClairvoyantConsensusPolicy", "ClairvoyantPolicy", "REFERENCE_POLICIES"]


def local_ceiling_weights(delta: torch.Tensor, a: Optional[torch.Tensor] = None) -> torch.Tensor:
    """w_i = max(0, sum_k a_k cos delta_ik) = max(0, Re z_i) of :func:`~marl_vaa.physics.array.hold_phasor`:
    delta [B, K, N] rad, point weights a [K] (sum 1; None: 1/K) -> [B, N]."""
    return hold_phasor(delta, a)[..., 0].clamp_min(0.0)


def consensus_ceiling_weights(delta: torch.Tensor, a: Optional[torch.Tensor] = None) -> torch.Tensor:
    """w_i = max(0, sum_k a_k cos(delta_ik - psi)), psi = arg sum_k a_k sum_i exp(j delta_ik): max(0, Re) of the
    rotated :func:`~marl_vaa.physics.array.hold_phasor`; delta [B, K, N] rad, point weights a [K] (sum 1; None:
    1/K) -> [B, N]."""
    return hold_phasor(delta, a, rotate=True)[..., 0].clamp_min(0.0)


def interval_optimum(score, starts: torch.Tensor, iters: int = 100, lr: float = 0.05) -> torch.Tensor:
    """Maximise an interval score over w in [0, 1]^N by projected Adam from several starts.

    ``score(w [B, S, N]) -> [B, S]`` (differentiable, scale-invariant in w, e.g. the interval-mean D);
    ``starts`` [B, S, N]. Each step clamps w to [0, 1] and rescales it to max 1 (an all-zero row goes
    back to its start). Returns the best [B, N] among the starts and every iterate, by ``score``.
    """
    B, S, N = starts.shape
    w = starts.detach().clone().requires_grad_(True)
    opt = torch.optim.Adam([w], lr=lr)
    with torch.no_grad():
        best_s = score(starts)
        best_w = starts.clone()
    for _ in range(int(iters)):
        opt.zero_grad()
        s = score(w)
        (-torch.log(s.clamp_min(1e-30)).sum()).backward()
        opt.step()
        with torch.no_grad():
            w.clamp_(0.0, 1.0)
            dead = w.amax(-1, keepdim=True) <= 1e-6
            w.copy_(torch.where(dead, starts, w / w.amax(-1, keepdim=True).clamp_min(1e-6)))
            s = score(w)
            better = s > best_s
            best_s = torch.where(better, s, best_s)
            best_w = torch.where(better.unsqueeze(-1), w.detach(), best_w)
    idx = best_s.argmax(-1)
    return best_w[torch.arange(B, device=starts.device), idx]


def scoring_path(core) -> torch.Tensor:
    """True positions (m) [B, K, N, 3] at the points where the coming step scores the beam, the same points
    as ``core.hold_offsets()``: the decision instant (decision timing), the end of the hold (end), or the
    decision instant and the K sub-steps of the hold (interval; ``core.peek_hold_positions()``)."""
    timing = core.config.beam_timing
    if timing == "decision":
        return core.positions.unsqueeze(1)
    path = core.peek_hold_positions()
    return path[:, -1:] if timing == "end" else torch.cat([core.positions.unsqueeze(1), path], 1)


def _hold(core) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(scoring path [B, K, N, 3], true delta there [B, K, N], the score's point weights [K])."""
    path = scoring_path(core)
    return path, hold_phase_errors(path, core.phases, core.bs, core.config.wavelength), hold_point_weights(core)


class ClairvoyantLocalPolicy(Policy):
    """w_i = max(0, mean over the hold of cos delta_i) with the true future (a ceiling, not causal)."""

    name = "clairvoyant_local"

    def act(self, obs, state, core, starts):
        _, delta, a = _hold(core)
        return local_ceiling_weights(delta, a).to(core.dtype)


class ClairvoyantConsensusPolicy(Policy):
    """clairvoyant_local rotated by the interval-mean common phase (a ceiling, not causal)."""

    name = "clairvoyant_consensus"

    def act(self, obs, state, core, starts):
        _, delta, a = _hold(core)
        return consensus_ceiling_weights(delta, a).to(core.dtype)


class ClairvoyantPolicy(Policy):
    """The optimum of the interval-mean D with the true future positions (a ceiling, not causal).

    Projected Adam (``iters`` steps, ``lr``) on ln(mean_k D_k(w)) in float64 from clairvoyant_consensus,
    clairvoyant_local and the decision-instant amplitude oracle; the best by the exact interval-mean D, so
    never below any of the three. docs/policies.md measures how close to the optimum it gets."""

    name = "clairvoyant"

    def __init__(self, iters: int = 50, lr: float = 0.05):
        if not isinstance(iters, int) or isinstance(iters, bool) or iters < 0:
            raise ValueError(f"iters must be an integer >= 0, got {iters!r}")
        if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
            raise ValueError(f"lr must be a finite number > 0, got {lr!r}")
        self.iters, self.lr = iters, float(lr)

    def act(self, obs, state, core, starts):
        path, delta, a = _hold(core)
        path, delta = path.double(), delta.double()
        phases = core.phases.double()
        w_oracle = core.oracle_weights().double()
        w0 = torch.stack([consensus_ceiling_weights(delta, a), local_ceiling_weights(delta, a), w_oracle], 1)  # [B, S, N]
        score = _interval_d(core.meter, path, phases)
        with torch.enable_grad():
            w = interval_optimum(score, w0, iters=self.iters, lr=self.lr)
        return w.to(core.dtype)


def _interval_d(meter, path: torch.Tensor, phases: torch.Tensor):
    """score(w [B, S, N]) -> linear D [B, S] of w held over the scoring ``path`` [B, K, N, 3] (m) as the step
    scores it: the environment's own ``meter`` (physics.beam.BeamMeter.hold_directivity, closed form,
    differentiable) and its trapezoid mean over the points (physics.beam.hold_mean; one point: itself)."""
    from ..physics.beam import hold_mean

    B, K, N, _ = path.shape

    def score(w: torch.Tensor) -> torch.Tensor:
        S = w.shape[1]
        p = path.unsqueeze(1).expand(B, S, K, N, 3).reshape(B * S, K, N, 3)
        ph = phases.unsqueeze(1).expand(B, S, N).reshape(B * S, N)
        return hold_mean(meter.hold_directivity(p, ph, w.reshape(B * S, N))[0]).reshape(B, S)

    return score


REFERENCE_POLICIES = {p.name: p for p in (ClairvoyantLocalPolicy, ClairvoyantConsensusPolicy, ClairvoyantPolicy)}
