"""The one beam measurement of the simulator: D (closed form) and M (training sampler) of weights, batched.

Everything that scores a weight vector the way the environment does goes through this module: the
core's step metrics, the oracle weights, the gradient oracle's differentiable terms and the
clairvoyant references' interval scores. Tensors are torch, shaped [B, N, ...] (positions in metres,
phases in radians, weights in [0, 1]); D and M are linear power ratios unless a name says dB.

The phases are the ones calibrated at t = 0; the phase centre is the swarm's centroid at the instant
measured (docs/model.md, sections 2-4 and 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import torch

from .array import coupling_matrix, directivity, pair_distances, sinc_kd
from .fused import KERNEL_NAMES, sidelobe_max
from .oracle import amplitude_oracle
from .sidelobes import inside_mainlobe

__all__ = ["D_FLOOR", "BeamMeter", "SidelobeTerms", "BeamTerms", "bs_direction", "phase_offsets", "coherent_power",
           "leave_one_out_directivity", "oracle_weights", "recovery_fraction", "MIN_GAP_DB", "hold_mean", "sidelobe_points",
           "OFF_WEIGHT", "SILENT_FRACTION", "off_fraction"]

D_FLOOR = 1e-3  #: linear directivity floor (-30 dB) so that an all-zero weight vector stays finite
MIN_GAP_DB = 0.1  #: recovery fraction is undefined where the oracle gains less than this (dB) over static
OFF_WEIGHT = 0.01  #: an element whose weight is below this (under -40 dB of full power) counts as switched off
SILENT_FRACTION = 0.9  #: a policy that switches off at least this share of the UAVs is reported as (nearly) silent


def bs_direction(positions: torch.Tensor, bs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Centroid [..., 3] (m) of ``positions`` [..., N, 3] and the unit direction [..., 3] from it to ``bs`` (m)."""
    c = positions.mean(-2)
    d = bs - c
    return c, d / d.norm(dim=-1, keepdim=True)


def phase_offsets(positions: torch.Tensor, phases: torch.Tensor, bs: torch.Tensor, k: float) -> torch.Tensor:
    """delta_i (rad, not wrapped) [..., N]: each element's field phase at the BS relative to the centroid.

    ``positions`` [..., N, 3] m, calibrated ``phases`` [..., N] rad, ``bs`` [3] m, wavenumber ``k`` rad/m.
    """
    c, u0 = bs_direction(positions, bs)
    return phases + k * torch.einsum("...nc,...c->...n", positions - c.unsqueeze(-2), u0)


def coherent_power(weights: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """|sum_i w_i exp(j delta_i)|^2 [...] for weights and phase offsets (rad) [..., N]."""
    return (weights * torch.cos(delta)).sum(-1) ** 2 + (weights * torch.sin(delta)).sum(-1) ** 2


def leave_one_out_directivity(weights: torch.Tensor, delta: torch.Tensor, Q: torch.Tensor) -> torch.Tensor:
    """Linear sphere D [..., N] of ``weights`` [..., N] with element i's weight set to 0, for every i (no floor).

    ``delta`` [..., N]: phase offsets at the BS (rad); ``Q`` [..., N, N]: the coupling matrix
    (:meth:`BeamMeter.coupling`). Closed form from the full sums: |S - z_i|^2 / (w'Qw - 2 w_i (Qw)_i +
    w_i^2 Q_ii), z_i = w_i exp(j delta_i), S = sum z; 0 where the remaining weights are all 0.
    """
    zr, zi = weights * torch.cos(delta), weights * torch.sin(delta)
    sr, si = zr.sum(-1, keepdim=True), zi.sum(-1, keepdim=True)
    p0 = (sr - zr) ** 2 + (si - zi) ** 2
    qw = (Q @ weights.unsqueeze(-1)).squeeze(-1)
    denom = (qw * weights).sum(-1, keepdim=True) - 2 * weights * qw + weights ** 2 * torch.diagonal(Q, dim1=-2, dim2=-1)
    return torch.where(denom > 1e-12, p0 / denom.clamp_min(1e-30), torch.zeros_like(p0))


def oracle_weights(positions: torch.Tensor, phases: torch.Tensor, bs: torch.Tensor,
                   wavelength: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Amplitude-oracle weights [..., N] (max 1) and their linear sphere D [...] at ``positions`` (m).

    The best amplitudes for D with the calibrated ``phases`` (rad) held fixed, the phase centre at the
    centroid and the BS at ``bs`` (m): physics.oracle.amplitude_oracle on centroid-relative positions.
    """
    c, u0 = bs_direction(positions, bs)
    return amplitude_oracle(positions - c.unsqueeze(-2), phases, u0, wavelength)


def recovery_fraction(d_db: float, static_db: float, oracle_db: float) -> float:
    """(D - D_static) / (D_oracle - D_static) of directivities in dB; nan where a value is missing or the
    oracle gains less than MIN_GAP_DB over static (nothing to recover: the ratio would be noise)."""
    vals = (d_db, static_db, oracle_db)
    if any(v is None or not math.isfinite(float(v)) for v in vals) or oracle_db - static_db < MIN_GAP_DB:
        return float("nan")
    return (d_db - static_db) / (oracle_db - static_db)


def off_fraction(weights: torch.Tensor) -> torch.Tensor:
    """Share of the elements switched off (weight < OFF_WEIGHT) per swarm: weights [..., N] (linear, in [0, 1])
    -> [...] in [0, 1]. All of them off puts D at the -30 dB floor (D_FLOOR)."""
    return (weights < OFF_WEIGHT).to(torch.float32).mean(-1)


@dataclass
class Beam:
    """Beam of one weight vector per env, at one instant or as a mean over points (tensors [B])."""

    D_lin: torch.Tensor
    M_lin: torch.Tensor
    p0: torch.Tensor  #: coherent power toward the BS, |AF(u0)|^2 (at the last point for a mean)


@dataclass
class SidelobeTerms:
    """Weight-independent sidelobe terms at one instant: cos / sin [B, N, P'] of the element phases toward the
    sampler's directions (P' = P/2 for an antipodal sampler; None with the compiled kernel, which forms them
    itself) and the main-lobe mask [B, P] bool."""

    cos: Optional[torch.Tensor]
    sin: Optional[torch.Tensor]
    inside: torch.Tensor


class BeamMeter:
    """Measures D and M the way the environment does, for a fixed training sampler.

    Args:
        directions: the sampler's unit directions [P, 3] (for an antipodal sampler: the first half,
            then their antipodes, in that order).
        antipodal: whether ``directions`` has that antipodal layout (one evaluation serves u and -u).
        wavelength: carrier wavelength (m).
        bs: base-station position [3] (m).
        domain: "sphere" (exact closed form) or "upper_hemisphere" (the paper's convention).
        kernel: "eager" (torch operations; the default) or "compiled" (the sidelobe maximum of M as one
            torch.compile'd kernel, :mod:`marl_vaa.physics.fused`: the same M up to float rounding, faster).

    ``sync_free`` (default: true on an accelerator, false on the CPU) chooses how the main-lobe mask is
    built: false tests only the directions near the BS direction (a data-dependent index, one host
    synchronisation per measurement; cheapest on a CPU), true tests every direction with a fixed-shape
    computation (no synchronisation; what a GPU wants). Both give the same mask.
    """

    kernel = "eager"  #: the class default: a meter pickled before the field existed (a checkpoint) reads eager

    def __init__(self, directions: torch.Tensor, antipodal: bool, wavelength: float, bs: torch.Tensor,
                 domain: str = "sphere", kernel: str = "eager"):
        if kernel not in KERNEL_NAMES:
            raise ValueError(f"kernel must be one of {', '.join(KERNEL_NAMES)}, got {kernel!r}")
        self.directions, self.antipodal, self.kernel = directions, bool(antipodal), kernel
        self.wavelength, self.bs, self.domain = float(wavelength), bs, domain
        self.k = 2.0 * math.pi / self.wavelength
        half = directions[: directions.shape[0] // 2] if self.antipodal else directions
        self._kU = (self.k * half).T.contiguous()  # [3, P] (or [3, P/2] for an antipodal sampler)
        self._dirT = directions.T.contiguous()  # [3, P]
        self.sync_free = directions.device.type != "cpu"

    # ---------------------------------------------------------------- pieces
    def geometry(self, positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(centroid-relative positions [B, N, 3] (m), unit BS direction u0 [B, 3], centroid [B, 3] (m))."""
        c, u0 = bs_direction(positions, self.bs)
        return positions - c.unsqueeze(1), u0, c

    def delta(self, rel: torch.Tensor, u0: torch.Tensor, phases: torch.Tensor) -> torch.Tensor:
        """delta_i (rad) [B, N] for centroid-relative positions ``rel`` [B, N, 3] toward ``u0`` [B, 3]."""
        return phases + self.k * torch.einsum("bnc,bc->bn", rel, u0)

    def coupling(self, rel: torch.Tensor, phases: torch.Tensor) -> torch.Tensor:
        """Q_ij = sinc(k |r_i - r_j|) cos(phase_i - phase_j) [B, N, N] (sphere domain only)."""
        return coupling_matrix(rel, self.wavelength) * torch.cos(phases.unsqueeze(-1) - phases.unsqueeze(-2))

    def directivity(self, rel, u0, phases, weights, p0, Q=None) -> torch.Tensor:
        """Linear D [B] of ``weights`` [B, N] (no floor); ``Q`` from :meth:`coupling` (sphere domain)."""
        if self.domain == "sphere":
            Q = self.coupling(rel, phases) if Q is None else Q
            denom = torch.einsum("bi,bij,bj->b", weights, Q, weights)
            return torch.where(denom > 0, p0 / denom.clamp_min(1e-30), torch.zeros_like(p0))
        return directivity(rel, torch.polar(weights, phases), u0, self.wavelength, domain=self.domain)

    def _theta(self, rel: torch.Tensor) -> torch.Tensor:
        """theta = k r . u (rad) [B, N, P/2] over the first half of an antipodal sampler (one matrix product)."""
        B, N, _ = rel.shape
        return (rel.reshape(B * N, 3) @ self._kU).reshape(B, N, -1)

    def sidelobe_terms(self, rel: torch.Tensor, u0: torch.Tensor, phases: torch.Tensor,
                       mainlobe: torch.Tensor) -> "SidelobeTerms":
        """The weight-independent part of the sidelobe measurement at one instant: cos and sin of the element
        phases toward the sampler's directions and the main-lobe mask (reusable for several weight vectors at
        the same positions)."""
        B = rel.shape[0]
        if self.kernel == "compiled":  # the compiled kernel forms cos and sin itself: only the mask is kept
            return SidelobeTerms(None, None, self.mainlobe_mask(u0, mainlobe))
        if self.antipodal:
            arg = self._theta(rel)
        else:
            arg = torch.baddbmm(phases.unsqueeze(-1), rel, self._kU.expand(B, 3, -1))  # [B, N, P]
        return SidelobeTerms(torch.cos(arg), torch.sin(arg), self.mainlobe_mask(u0, mainlobe))

    def sample_power(self, rel: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor,
                     terms: Optional["SidelobeTerms"] = None) -> torch.Tensor:
        """|AF|^2 [B, P] on the sampler's directions, positions ``rel`` [B, N, 3] relative to the centroid
        (``terms``: the precomputed :meth:`sidelobe_terms` of these positions, else computed here)."""
        B = rel.shape[0]
        if terms is not None and terms.cos is None:  # terms of the compiled kernel: only the mask
            terms = None
        if not self.antipodal:
            if terms is None:
                phase = torch.baddbmm(phases.unsqueeze(-1), rel, self._kU.expand(B, 3, -1))  # [B, N, P]
                cos, sin = torch.cos(phase), torch.sin(phase)
            else:
                cos, sin = terms.cos, terms.sin
            w = weights.unsqueeze(1)
            re = torch.bmm(w, cos).squeeze(1)
            im = torch.bmm(w, sin).squeeze(1)
            return re * re + im * im
        # u and -u from one evaluation of theta = k r . u over the first half of the directions:
        # AF(+-u) = sum (wc + j ws) (cos theta +- j sin theta), wc = w cos(phase), ws = w sin(phase)
        if terms is None:
            theta = self._theta(rel)
            cos, sin = torch.cos(theta), torch.sin(theta)
        else:
            cos, sin = terms.cos, terms.sin
        coef = torch.stack([weights * torch.cos(phases), weights * torch.sin(phases)], 1)  # [B, 2, N]
        c = torch.bmm(coef, cos)  # [B, 2, P/2]: (wc.cos, ws.cos)
        s = torch.bmm(coef, sin)  # (wc.sin, ws.sin)
        re_p, im_p = c[:, 0] - s[:, 1], s[:, 0] + c[:, 1]
        re_m, im_m = c[:, 0] + s[:, 1], c[:, 1] - s[:, 0]
        return torch.cat([re_p * re_p + im_p * im_p, re_m * re_m + im_m * im_m], -1)

    def mainlobe_mask(self, u0: torch.Tensor, mainlobe: torch.Tensor) -> torch.Tensor:
        """[B, P] bool: sampler directions inside the main lobe around ``u0`` (radii ``mainlobe`` [B, C] rad)."""
        # only directions within the largest first-null angle need the azimuthal test
        near = (u0 @ self._dirT) > torch.cos(mainlobe.amax(-1, keepdim=True))  # [B, P]
        if self.sync_free:
            return near & inside_mainlobe(self.directions.expand(u0.shape[0], -1, -1), u0, mainlobe)
        if not bool(near.any()):  # the usual case: no sampler direction is that close to u0
            return near
        pairs = near.nonzero()
        if pairs.numel():
            b, p = pairs[:, 0], pairs[:, 1]
            near[b, p] = inside_mainlobe(self.directions[p].unsqueeze(1), u0[b], mainlobe[b]).squeeze(1)
        return near

    def sidelobe_ratio(self, rel, u0, phases, weights, p0, mainlobe,
                       terms: Optional["SidelobeTerms"] = None) -> torch.Tensor:
        """Linear M [B]: max sidelobe power outside the main lobe over |AF(u0)|^2, clamped to [1e-6, 1e6];
        an (all but) zero excitation counts as M = 1 (0 dB). ``terms``: :meth:`sidelobe_terms` of these positions."""
        inside = self.mainlobe_mask(u0, mainlobe) if terms is None else terms.inside
        if self.kernel == "compiled":
            side = sidelobe_max(rel, self._kU, phases, weights, inside, self.antipodal)
        else:
            power = self.sample_power(rel, phases, weights, terms)  # [B, P]
            side = torch.where(inside, torch.zeros_like(power), power).amax(-1)
        m_lin = (side / p0.clamp_min(1e-30)).clamp(1e-6, 1e6)
        # an (all but) zero excitation has no beam: count its sidelobe level as 0 dB rather than letting
        # 0 / 0 read as -60 dB, which would make "switch everything off" the best db / ratio reward
        silent = weights.sum(-1) <= 1e-6
        return torch.where(silent, torch.ones_like(m_lin), m_lin)

    # ---------------------------------------------------------------- whole measurements
    def measure(self, positions: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor, mainlobe: torch.Tensor,
                static_weights: Optional[torch.Tensor] = None,
                terms: Optional["SidelobeTerms"] = None) -> tuple[Beam, Optional[torch.Tensor]]:
        """Beam of ``weights`` [B, N] at ``positions`` [B, N, 3] (D floored at D_FLOOR) and, if given, the
        linear D [B] of ``static_weights`` at the same instant (unfloored). ``terms``: :meth:`sidelobe_terms` of
        these positions if already computed (the result is the same)."""
        rel, u0, _ = self.geometry(positions)
        delta = self.delta(rel, u0, phases)
        p0 = coherent_power(weights, delta)
        d_static = None
        if self.domain == "sphere":
            # one Q for both weight vectors (physics.directivity's closed form in real arithmetic)
            Q = self.coupling(rel, phases)
            d_lin = self.directivity(rel, u0, phases, weights, p0, Q)
            if static_weights is not None:
                d_static = coherent_power(static_weights, delta) / torch.einsum(
                    "bi,bij,bj->b", static_weights, Q, static_weights)
        else:
            d_lin = self.directivity(rel, u0, phases, weights, p0)
            if static_weights is not None:
                d_static = self.directivity(rel, u0, phases, static_weights, None)
        d_lin = d_lin.clamp_min(D_FLOOR)
        m_lin = self.sidelobe_ratio(rel, u0, phases, weights, p0, mainlobe, terms)
        return Beam(D_lin=d_lin, M_lin=m_lin, p0=p0), d_static

    def _hold_points(self, path: torch.Tensor, phases: torch.Tensor):
        """The K points of ``path`` [B, K, N, 3] (m) as B * K rows: (centroid-relative positions [B K, N, 3],
        BS directions [B K, 3], phases [B K, N] (rad))."""
        B, K, N, _ = path.shape
        rel, u0, _ = self.geometry(path.reshape(B * K, N, 3))
        return rel, u0, phases.unsqueeze(1).expand(B, K, N).reshape(B * K, N)

    def hold_directivity(self, path: torch.Tensor, phases: torch.Tensor, *weights: torch.Tensor) -> list:
        """Linear D [B, K] (floored at D_FLOOR) of each weight vector [B, N] held over positions ``path``
        [B, K, N, 3] (m), one coupling matrix per point shared by all of them."""
        B, K, N, _ = path.shape
        rel, u0, ph = self._hold_points(path, phases)
        delta = self.delta(rel, u0, ph)
        out = []
        if self.domain == "sphere":
            # Q = sinc(k |r_i - r_j|) cos(phase_i - phase_j): the phase factor is the same at every point
            S = sinc_kd(pair_distances(rel), self.k)
            cos_ph = torch.cos(phases.unsqueeze(-1) - phases.unsqueeze(-2)).unsqueeze(1)  # [B, 1, N, N]
            Q = (S.reshape(B, K, N, N) * cos_ph).reshape(B * K, N, N)
        for w in weights:
            w = w.unsqueeze(1).expand(B, K, N).reshape(B * K, N)
            p0 = coherent_power(w, delta)
            if self.domain == "sphere":
                denom = (torch.bmm(Q, w.unsqueeze(-1)).squeeze(-1) * w).sum(-1)
                d = torch.where(denom > 0, p0 / denom.clamp_min(1e-30), torch.zeros_like(p0))
            else:
                d = self.directivity(rel, u0, ph, w, p0)
            out.append(d.clamp_min(D_FLOOR).reshape(B, K))
        return out

    def hold_leave_one_out(self, path: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Linear D [B, K, N] (floored at D_FLOOR) at the positions ``path`` [B, K, N, 3] (m) of ``weights``
        [B, N] with UAV i's weight set to 0, for every UAV i (the swarm's beam without UAV i)."""
        B, K, N, _ = path.shape
        rel, u0, ph = self._hold_points(path, phases)
        w = weights.unsqueeze(1).expand(B, K, N).reshape(B * K, N)
        delta = self.delta(rel, u0, ph)
        if self.domain == "sphere":
            d = leave_one_out_directivity(w, delta, self.coupling(rel, ph))
        else:  # no closed form: N weight vectors through the general directivity
            w_out = w.unsqueeze(1) * (1.0 - torch.eye(N, dtype=w.dtype, device=w.device))  # [B K, N (out), N]
            rep = lambda x: x.unsqueeze(1).expand(B * K, N, *x.shape[1:]).reshape(B * K * N, *x.shape[1:])
            d = self.directivity(rep(rel), rep(u0), rep(ph), w_out.reshape(B * K * N, N), None).reshape(B * K, N)
            d = torch.where(w_out.sum(-1) > 0, d, torch.zeros_like(d))  # no weight left: no beam (0/0)
        return d.clamp_min(D_FLOOR).reshape(B, K, N)

    def hold_sidelobes(self, path: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor,
                       mainlobe: torch.Tensor, keep_terms: bool = False):
        """Linear M [B, K] of ``weights`` [B, N] held over positions ``path`` [B, K, N, 3] (m); with
        ``keep_terms`` also the :class:`SidelobeTerms` of the points (flattened to B * K rows)."""
        B, K, N, _ = path.shape
        rel, u0, ph = self._hold_points(path, phases)
        w = weights.unsqueeze(1).expand(B, K, N).reshape(B * K, N)
        ml = mainlobe.unsqueeze(1).expand(B, K, mainlobe.shape[-1]).reshape(B * K, -1)
        p0 = coherent_power(w, self.delta(rel, u0, ph))
        terms = self.sidelobe_terms(rel, u0, ph, ml) if keep_terms else None
        m = self.sidelobe_ratio(rel, u0, ph, w, p0, ml, terms).reshape(B, K)
        return (m, terms) if keep_terms else m

    def score_hold(self, path: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor, mainlobe: torch.Tensor,
                   m_points: Optional[int] = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Hold-interval mean linear (D, M) [B] of ``weights`` [B, N] held over ``path`` [B, K + 1, N, 3] (m):
        the decision instant t, then the K sub-step points t + k dt / K (k = 1..K); a single point [B, 1, N, 3]
        scores that instant.

        D is the trapezoid mean (:func:`hold_mean`) of the closed-form D (floored at D_FLOOR) at all K + 1
        points; M the trapezoid mean of the linear sidelobe ratio at the decision instant and ``m_points`` of
        the sub-steps (None: all K), see :func:`sidelobe_points`. The clairvoyant references score with this.
        """
        K = path.shape[1] - 1
        d = hold_mean(self.hold_directivity(path, phases, weights)[0])
        idx = [0] if K == 0 else sidelobe_points(K, K if m_points is None else m_points)
        m = hold_mean(self.hold_sidelobes(path[:, idx], phases, weights, mainlobe))
        return d, m


def hold_mean(x: torch.Tensor) -> torch.Tensor:
    """Trapezoid mean [B] over evenly spaced points [B, K + 1] of the hold (first: the decision instant,
    last: the end); a single point [B, 1] is its own mean."""
    if x.shape[-1] == 1:
        return x[..., 0]
    return (x[..., 1:-1].sum(-1) + 0.5 * (x[..., 0] + x[..., -1])) / (x.shape[-1] - 1)


def sidelobe_points(n_substeps: int, m_points: int) -> list[int]:
    """Indices into the K + 1 hold points (0 = the decision instant) where M is measured: the decision
    instant and ``m_points`` evenly spaced sub-steps ending at the end of the hold, 0, K/m, 2K/m, ..., K
    (``m_points`` must divide K)."""
    if not (1 <= m_points <= n_substeps and n_substeps % m_points == 0):
        raise ValueError(f"m_points must divide the {n_substeps} hold sub-steps, got {m_points!r}")
    return [j * (n_substeps // m_points) for j in range(m_points + 1)]


class BeamTerms:
    """Differentiable ln D and ln M of a :class:`BeamMeter`'s measurement for fixed positions.

    ``positions`` [B, N, 3] m, ``phases`` [B, N] rad, ``mainlobe`` [B, C] rad. :meth:`log_ratio` gives a
    smooth ln(D/M) (log-sum-exp over the sidelobe directions) for gradients and the exact one.
    """

    def __init__(self, meter: BeamMeter, positions: torch.Tensor, phases: torch.Tensor, mainlobe: torch.Tensor):
        self.meter, self.phases = meter, phases
        self.rel, self.u0, _ = meter.geometry(positions)
        self.delta = meter.delta(self.rel, self.u0, phases)
        self.Q = meter.coupling(self.rel, phases) if meter.domain == "sphere" else None
        self.inside = meter.mainlobe_mask(self.u0, mainlobe)

    def log_ratio(self, w: torch.Tensor, temp: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(smooth ln(D/M) for the gradient, true ln(D/M) with the measurement's clamps) [B] for weights w [B, N]
        at log-sum-exp temperature ``temp`` (natural-log units)."""
        p0 = coherent_power(w, self.delta)
        if self.Q is not None:
            denom = torch.einsum("bi,bij,bj->b", w, self.Q, w)
            d_lin = p0 / denom.clamp_min(1e-30)
        else:
            d_lin = self.meter.directivity(self.rel, self.u0, self.phases, w, p0)
        power = self.meter.sample_power(self.rel, self.phases, w)  # [B, P]
        log_side = torch.log(power.clamp_min(1e-30)).masked_fill(self.inside, -math.inf)
        log_p0 = torch.log(p0.clamp_min(1e-30))
        smooth_m = temp * torch.logsumexp(log_side / temp, -1) - log_p0
        smooth = torch.log(d_lin.clamp_min(D_FLOOR)) - smooth_m
        with torch.no_grad():
            m_lin = (torch.exp(log_side.amax(-1)) / p0.clamp_min(1e-30)).clamp(1e-6, 1e6)
            hard = torch.log(d_lin.detach().clamp_min(D_FLOOR)) - torch.log(m_lin)
        return smooth, hard
