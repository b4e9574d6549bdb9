"""Maximum sidelobe level M and the samplers that measure it.

M = 10 log10( max_{u outside the main lobe} |AF(u)|^2 / |AF(u0)|^2 ) in dB. M depends on how the
sphere is searched (docs/model.md, section 3: a 1-degree grid cannot resolve the 2-5 mrad lobes of
a 50 m aperture at 0.1 m), so every M the project reports names the sampler that measured it:

- ``FibonacciSampler(n_points)``: a fixed, near-uniform set of directions (cheap; training).
  Give it a ``seed`` to rotate the lattice randomly: a held-out set of directions.
- ``GridSampler(step_deg)``: the paper's theta-phi grid.
- ``RefinedSampler(...)``: a lattice whose step the array's own aperture sets, evaluated on
  tangent-plane patches as matrix products, whose best block maxima are then climbed to their
  peak by trust-region Newton steps (evaluation).
- ``DenseSampler(...)``: brute force, a dense Fibonacci pass whose best candidates climb by a
  shrinking pattern search; the slow reference. ``python -m marl_vaa.bench.sidelobes`` measures
  the refined sampler's error against it.

The main lobe is explicit: ``mainlobe=None`` excludes the region around u0 bounded by the first
null along 16 azimuthal cuts through the beam (interpolated in azimuth); a float excludes a cone
of that half-angle (radians).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Union

import torch

from ._backend import as_tensor, numpy_in_numpy_out
from .array import array_factor

__all__ = [
    "fibonacci_directions",
    "grid_directions",
    "FibonacciSampler",
    "GridSampler",
    "RefinedSampler",
    "DenseSampler",
    "make_sampler",
    "mainlobe_radius",
    "inside_mainlobe",
    "tangent_basis",
    "max_sidelobe_level",
    "SAMPLER_NAMES",
    "SAMPLERS",
    "FIXED_SAMPLER_NAMES",
]

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def _random_rotation(seed: int, dtype, device) -> torch.Tensor:
    g = torch.Generator().manual_seed(int(seed))
    q, r = torch.linalg.qr(torch.randn(3, 3, generator=g, dtype=torch.float64))
    q = q * torch.sign(torch.diagonal(r))
    if torch.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q.to(dtype=dtype, device=device)


def fibonacci_directions(n_points: int, *, start: int = 0, stop: int | None = None, seed: int | None = None,
                         device="cpu", dtype=torch.float32) -> torch.Tensor:
    """Unit vectors of the Fibonacci sphere lattice of ``n_points`` points, rows start..stop-1.

    Spacing is about sqrt(4 pi / n_points) rad. ``seed`` rotates the lattice randomly. -> (P, 3).
    """
    stop = n_points if stop is None else stop
    i = torch.arange(start, stop, dtype=torch.float64, device=device)
    z = 1.0 - (2.0 * i + 1.0) / n_points
    r = torch.sqrt(torch.clamp(1.0 - z * z, min=0.0))
    phi = torch.remainder(i * _GOLDEN_ANGLE, 2 * math.pi)
    u = torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], dim=-1)
    if seed is not None:
        u = u @ _random_rotation(seed, torch.float64, device).T
    return u.to(dtype)


def grid_directions(step_deg: float, *, device="cpu", dtype=torch.float32) -> torch.Tensor:
    """Theta-phi grid (the paper's kind): theta 0..180 deg and phi 0..360 deg at ``step_deg``. -> (P, 3)."""
    if not step_deg > 0:
        raise ValueError(f"grid step_deg must be > 0 degrees, got {step_deg!r}")
    nt = int(round(180.0 / step_deg)) + 1
    nph = int(round(360.0 / step_deg))
    th = torch.linspace(0, math.pi, nt, dtype=torch.float64)
    ph = torch.arange(nph, dtype=torch.float64) * (2 * math.pi / nph)
    T, PH = torch.meshgrid(th, ph, indexing="ij")
    u = torch.stack([torch.sin(T) * torch.cos(PH), torch.sin(T) * torch.sin(PH), torch.cos(T)], -1).reshape(-1, 3)
    return u.to(device=device, dtype=dtype)


def tangent_basis(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit vectors orthogonal to the unit vectors u (..., 3) and to each other."""
    ref = torch.zeros_like(u)
    use_x = u[..., 2].abs() > 0.9
    ref[..., 0] = use_x.to(u.dtype)
    ref[..., 2] = (~use_x).to(u.dtype)
    e1 = torch.linalg.cross(u, ref)
    e1 = e1 / torch.linalg.norm(e1, dim=-1, keepdim=True)
    e2 = torch.linalg.cross(u, e1)
    return e1, e2


def _power(positions, excitations, directions, wavelength) -> torch.Tensor:
    return array_factor(positions, excitations, directions, wavelength).abs().square()


@numpy_in_numpy_out
def mainlobe_radius(positions, excitations, direction, wavelength: float, n_cuts: int = 16, n_steps: int = 256):
    """First-null angle (rad) of the main lobe along ``n_cuts`` cuts through the beam -> (..., n_cuts).

    Cut c leaves u0 along azimuth 2 pi c / n_cuts in the tangent basis of u0 (``tangent_basis``).
    Along each cut the pattern is sampled from u0 outward to 3 lambda / sigma_c (sigma_c the rms
    extent of the array across that cut) in ``n_steps`` steps; the first local minimum is the
    first null of that cut (the end of the range if there is none, as along a linear array's
    axis of symmetry). The main lobe is the region inside these radii, linearly interpolated in
    azimuth (``inside_mainlobe``).
    """
    a = as_tensor(excitations, like=positions, complex_=True)
    u0 = as_tensor(direction, like=positions)
    e1, e2 = tangent_basis(u0)
    alpha = torch.arange(n_cuts, dtype=positions.dtype, device=positions.device) * (2 * math.pi / n_cuts)
    e = torch.cos(alpha)[:, None] * e1.unsqueeze(-2) + torch.sin(alpha)[:, None] * e2.unsqueeze(-2)  # (..., C, 3)
    proj = torch.einsum("...nc,...kc->...kn", positions, e)
    sigma = proj.std(dim=-1).clamp_min(wavelength)  # (..., C)
    frac = torch.arange(1, n_steps + 1, dtype=positions.dtype, device=positions.device) / n_steps
    theta = (3.0 * wavelength / sigma).clamp_max(math.pi).unsqueeze(-1) * frac  # (..., C, S)
    theta = torch.cat([torch.zeros_like(theta[..., :1]), theta], dim=-1)
    u = torch.cos(theta).unsqueeze(-1) * u0[..., None, None, :] + torch.sin(theta).unsqueeze(-1) * e.unsqueeze(-2)
    shape = u.shape
    p = _power(positions, a, u.reshape(*shape[:-3], -1, 3), wavelength).reshape(shape[:-1])
    rising = p[..., 1:] > p[..., :-1] * (1 + 1e-9)  # (..., C, S)
    last = torch.full_like(rising[..., 0], n_steps, dtype=torch.long)
    idx = torch.where(rising.any(-1), rising.to(torch.int8).argmax(-1), last)
    return torch.gather(theta, -1, idx.unsqueeze(-1)).squeeze(-1)


def inside_mainlobe(directions: torch.Tensor, direction: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
    """True where a unit vector (..., P, 3) lies inside the main lobe around ``direction`` (..., 3).

    ``radii`` (..., C) are the first-null angles of ``mainlobe_radius`` (or one angle, (...,) or
    (..., 1), for a cone); the boundary is linearly interpolated in azimuth. -> bool (..., P).
    """
    cos_t = torch.einsum("...pc,...c->...p", directions, direction)
    if radii.dim() == direction.dim() - 1:
        radii = radii.unsqueeze(-1)
    n_cuts = radii.shape[-1]
    if n_cuts == 1:
        return cos_t > torch.cos(radii)
    e1, e2 = tangent_basis(direction)
    az = torch.atan2(torch.einsum("...pc,...c->...p", directions, e2), torch.einsum("...pc,...c->...p", directions, e1))
    pos = torch.remainder(az, 2 * math.pi) * (n_cuts / (2 * math.pi))
    lo = pos.floor().long().clamp_max(n_cuts - 1)
    frac = pos - lo.to(pos.dtype)
    hi = torch.remainder(lo + 1, n_cuts)
    r = torch.gather(radii, -1, lo) * (1 - frac) + torch.gather(radii, -1, hi) * frac
    return cos_t > torch.cos(r)


class _FixedSampler:
    """A sampler that evaluates the pattern on a fixed set of directions."""

    chunk: int = 1 << 15

    def directions(self, device="cpu", dtype=torch.float32) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def search(self, positions, excitations, direction, wavelength, radius):
        """Max sidelobe power ratio (...,) and its direction (..., 3), outside the cone ``radius``."""
        u = self.directions(positions.device, positions.dtype)
        u0 = direction
        p0 = _power(positions, excitations, u0.unsqueeze(-2), wavelength)[..., 0]
        best = torch.full(positions.shape[:-2], -1.0, dtype=positions.dtype, device=positions.device)
        best_u = torch.zeros(*positions.shape[:-2], 3, dtype=positions.dtype, device=positions.device)
        for s in range(0, u.shape[0], self.chunk):
            uc = u[s : s + self.chunk]
            p = _power(positions, excitations, uc, wavelength)
            inside = inside_mainlobe(uc.expand(*u0.shape[:-1], -1, 3), u0, radius)
            p = torch.where(inside, torch.full_like(p, -1.0), p)
            val, arg = p.max(-1)
            better = val > best
            best = torch.where(better, val, best)
            best_u = torch.where(better.unsqueeze(-1), uc[arg], best_u)
        return best / p0, best_u


@dataclass
class FibonacciSampler(_FixedSampler):
    """Fibonacci sphere of ``n_points`` directions; ``seed`` rotates it (held-out directions).

    With ``antipodal=True`` the set is the upper half of a Fibonacci lattice of ``n_points``
    points plus the antipode of each (still near-uniform): the simulator core then gets the
    pattern at u and -u from one sin/cos evaluation, since exp(-j k r.u) = conj(exp(j k r.u)).
    """

    n_points: int = 4096
    seed: int | None = None
    antipodal: bool = False

    def __post_init__(self):
        if int(self.n_points) < 16:
            raise ValueError(f"FibonacciSampler n_points must be >= 16, got {self.n_points!r}")
        if self.antipodal and int(self.n_points) % 2:
            raise ValueError(f"an antipodal FibonacciSampler needs an even n_points, got {self.n_points!r}")

    def directions(self, device="cpu", dtype=torch.float32) -> torch.Tensor:
        """(n_points, 3) unit vectors; antipodal: the first half, then their antipodes."""
        if not self.antipodal:
            return fibonacci_directions(int(self.n_points), seed=self.seed, device=device, dtype=dtype)
        half = fibonacci_directions(int(self.n_points), stop=int(self.n_points) // 2, seed=self.seed,
                                    device=device, dtype=dtype)
        return torch.cat([half, -half], dim=0)

    def describe(self) -> str:
        extra = (f", seed={self.seed}" if self.seed is not None else "") + (", antipodal" if self.antipodal else "")
        return f"fibonacci(n_points={self.n_points}{extra})"


@dataclass
class GridSampler(_FixedSampler):
    """The paper's theta-phi grid at ``step_deg`` degrees."""

    step_deg: float = 1.0

    def __post_init__(self):
        if not self.step_deg > 0:
            raise ValueError(f"GridSampler step_deg must be > 0 degrees, got {self.step_deg!r}")

    def directions(self, device="cpu", dtype=torch.float32) -> torch.Tensor:
        """(P, 3) unit vectors of the grid."""
        return grid_directions(self.step_deg, device=device, dtype=dtype)

    def describe(self) -> str:
        return f"grid(step_deg={self.step_deg})"


@dataclass
class DenseSampler:
    """Brute force: a dense Fibonacci pass, then local refinement of its ``top_k`` best directions.

    The reference that ``RefinedSampler`` is checked against (slow: about 2.7 s of CPU per swarm at
    N = 16 with the defaults on one thread, docs/sidelobe_accuracy.md). Each candidate climbs to its
    local peak by a 3x3 pattern search in the tangent plane whose step starts at half the coarse
    spacing and halves whenever no neighbour is higher, ``rounds`` times. Directions inside the main
    lobe are never accepted.
    """

    coarse_points: int = 1 << 22
    top_k: int = 1024
    rounds: int = 40
    chunk: int = 1 << 15

    def __post_init__(self):
        if int(self.coarse_points) < 16 or int(self.top_k) < 1 or int(self.rounds) < 1:
            raise ValueError("DenseSampler needs coarse_points >= 16, top_k >= 1, rounds >= 1; got "
                             f"{self.coarse_points!r}, {self.top_k!r}, {self.rounds!r}")

    def describe(self) -> str:
        return f"dense(coarse_points={self.coarse_points}, top_k={self.top_k}, rounds={self.rounds})"

    def search(self, positions, excitations, direction, wavelength, radius):
        """Max sidelobe power ratio (...,) and its direction (..., 3), outside the cone ``radius``."""
        batch = positions.shape[:-2]
        pos = positions.reshape(-1, *positions.shape[-2:])
        a = excitations.reshape(-1, excitations.shape[-1])
        u0 = direction.reshape(-1, 3)
        rad = radius.reshape(B := pos.shape[0], -1)
        K = int(min(self.top_k, self.coarse_points))
        p0 = _power(pos, a, u0.unsqueeze(-2), wavelength)[:, 0]
        # 1) dense pass, keeping a running top-K per batch element
        top_v = torch.full((B, K), -1.0, dtype=pos.dtype, device=pos.device)
        top_u = torch.zeros(B, K, 3, dtype=pos.dtype, device=pos.device)
        chunk = max(K, int(self.chunk) // max(1, B))
        for s in range(0, int(self.coarse_points), chunk):
            uc = fibonacci_directions(int(self.coarse_points), start=s, stop=min(s + chunk, int(self.coarse_points)),
                                      device=pos.device, dtype=pos.dtype)
            p = _power(pos, a, uc, wavelength)
            inside = inside_mainlobe(uc.expand(B, -1, 3), u0, rad)
            p = torch.where(inside, torch.full_like(p, -1.0), p)
            v = torch.cat([top_v, p], dim=1)
            cand = torch.cat([top_u, uc.expand(B, -1, -1)], dim=1)
            top_v, idx = v.topk(K, dim=1)
            top_u = torch.gather(cand, 1, idx.unsqueeze(-1).expand(-1, -1, 3))
        # 2) pattern search around each candidate
        h = torch.full((B, K), 0.5 * math.sqrt(4 * math.pi / int(self.coarse_points)), dtype=pos.dtype, device=pos.device)
        off = torch.tensor([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=pos.dtype, device=pos.device)
        centre = 4
        for _ in range(int(self.rounds)):
            e1, e2 = tangent_basis(top_u)
            step = h[..., None, None] * (off[:, :1] * e1.unsqueeze(-2) + off[:, 1:] * e2.unsqueeze(-2))
            trial = top_u.unsqueeze(-2) + step  # (B, K, 9, 3)
            trial = trial / torch.linalg.norm(trial, dim=-1, keepdim=True)
            p = _power(pos, a, trial.reshape(B, K * 9, 3), wavelength).reshape(B, K, 9)
            inside = inside_mainlobe(trial.reshape(B, K * 9, 3), u0, rad).reshape(B, K, 9)
            p = torch.where(inside, torch.full_like(p, -1.0), p)
            p[..., centre] = torch.maximum(p[..., centre], top_v)
            v, j = p.max(-1)
            stay = j == centre
            top_u = torch.gather(trial, 2, j[..., None, None].expand(-1, -1, 1, 3)).squeeze(2)
            top_v = v
            h = torch.where(stay, 0.5 * h, h)
        val, arg = top_v.max(-1)
        best_u = top_u[torch.arange(B, device=pos.device), arg]
        return (val / p0).reshape(batch), best_u.reshape(*batch, 3)


# ---------------------------------------------------------------------------------------------
# RefinedSampler: a lattice set by the array's own aperture, evaluated patch by patch as a matrix
# product (no trigonometry per direction), then Newton refinement of the best block maxima.
# ---------------------------------------------------------------------------------------------

# largest phase error (rad) the separable patch approximation may make on any element
_PATCH_PHASE_TOL = 0.1
# candidates are the maxima of disjoint blocks of this many lattice rows x columns
_BLOCK = (2, 4)


@functools.lru_cache(maxsize=16)
def _band_cells(half: float) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]:
    """A partition of the sphere into near-square cells about ``2 half`` rad across, in groups: the two
    polar caps (radius ``half`` about +-z), then latitude bands of equal height cut into equal longitude spans.

    -> per group: centres (P, 3), tangent bases e1 (east), e2 = u_c x e1 and boundary samples (P, 128, 3),
    float64 (cached: callers must not modify them).
    """
    f = torch.linspace(0.0, 1.0, 32, dtype=torch.float64)
    n_bands = max(1, math.ceil((math.pi - 2 * half) / (2 * half)))
    edges = torch.linspace(half, math.pi - half, n_bands + 1, dtype=torch.float64).tolist()

    def sph(theta, phi):
        return torch.stack([torch.sin(theta) * torch.cos(phi), torch.sin(theta) * torch.sin(phi), torch.cos(theta)], -1)

    groups = []
    for pole in (1.0, -1.0):  # the caps: every boundary sample at angle ``half`` from the pole
        phi = torch.linspace(0, 2 * math.pi, 128, dtype=torch.float64)
        th = torch.full_like(phi, half if pole > 0 else math.pi - half)
        uc = torch.tensor([[0.0, 0.0, pole]], dtype=torch.float64)
        e1 = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)
        groups.append((uc, e1, torch.linalg.cross(uc, e1), sph(th, phi)[None]))
    for lo, hi in zip(edges[:-1], edges[1:]):
        widest = 1.0 if lo <= math.pi / 2 <= hi else max(math.sin(lo), math.sin(hi))
        n = max(3, math.ceil(2 * math.pi * widest / (2 * half)))
        phi_lo = torch.arange(n, dtype=torch.float64) * (2 * math.pi / n)
        phi_hi = phi_lo + 2 * math.pi / n
        phi_c = 0.5 * (phi_lo + phi_hi)
        uc = sph(torch.full((n,), 0.5 * (lo + hi), dtype=torch.float64), phi_c)
        e1 = torch.stack([-torch.sin(phi_c), torch.cos(phi_c), torch.zeros_like(phi_c)], -1)
        span_phi = phi_lo[:, None] + (phi_hi - phi_lo)[:, None] * f
        span_th = lo + (hi - lo) * f.expand(n, -1)
        th = torch.cat([torch.full_like(span_phi, lo), torch.full_like(span_phi, hi), span_th, span_th], -1)
        ph = torch.cat([span_phi, span_phi, phi_lo[:, None].expand(-1, 32), phi_hi[:, None].expand(-1, 32)], -1)
        groups.append((uc, e1, torch.linalg.cross(uc, e1), sph(th, ph)))
    return groups


def _sphere_patches(half_extent: float, cov: torch.Tensor, k: float, spacing: float, max_step: float,
                    min_sigma: float):
    """Tangent-plane patches covering the sphere, in groups, for arrays of position covariances ``cov``
    (B, 3, 3) m^2 whose elements lie within ``half_extent`` (rad of phase: k times metres) of a plane
    through their centroid.

    Each patch is a cell of ``_band_cells`` (its pole turned onto the arrays' thinnest principal axis)
    with its own tangent basis (e1, e2) and a lattice of orthographic coordinates (s, t) covering the
    cell: u = sqrt(1 - s^2 - t^2) u_c + s e1 + t e2. The step along e (rad) is ``spacing`` / (k sigma_e),
    sigma_e = sqrt(e^T cov e) the arrays' rms extent along e (the widest over the group's patches and
    the batch, >= ``min_sigma``), and at most ``max_step``. The cells are small enough that the separable
    phase model of ``_patch_power`` errs by at most ``_PATCH_PHASE_TOL`` rad.
    -> list of (u_c (P, 3), e1, e2, s (P, S), t (P, T), step_s, step_t), float64 on the CPU.
    """
    _, vec = torch.linalg.eigh(cov.mean(0))
    pole = vec[:, 0]
    x, y = tangent_basis(pole)
    rot = torch.stack([x, y, pole], -1)  # local z -> pole

    def step(e):
        sig = torch.einsum("pc,bcd,pd->bp", e, cov, e).clamp_min(0).sqrt().amax().clamp_min(min_sigma)
        return min(max_step, float(spacing / (k * sig)))

    # cell half-sizes run down the ladder 0.4 * 0.9^j rad (so that cells are reused across calls), from
    # the first rung below the estimate s = t = half, zeta s^2 t^2 / 4 = tolerance
    guess = (4 * _PATCH_PHASE_TOL / max(half_extent, 1e-9)) ** 0.25
    j = max(0, math.ceil(math.log(min(guess, 0.4) / 0.4) / math.log(0.9) - 1e-9))
    while True:
        half = 0.4 * 0.9 ** j
        out, worst, rho_max = [], 0.0, 0.0
        for uc, e1, e2, edge in _band_cells(half):
            uc, e1, e2, edge = uc @ rot.T, e1 @ rot.T, e2 @ rot.T, edge @ rot.T
            hs, ht = step(e1), step(e2)
            s_b, t_b = (edge * e1[:, None]).sum(-1), (edge * e2[:, None]).sum(-1)
            s_mid, t_mid = 0.5 * (s_b.amax(1) + s_b.amin(1)), 0.5 * (t_b.amax(1) + t_b.amin(1))
            S = int(math.ceil(float((s_b.amax(1) - s_b.amin(1)).max()) / hs)) + 1
            T = int(math.ceil(float((t_b.amax(1) - t_b.amin(1)).max()) / ht)) + 1
            S, T = -(-S // _BLOCK[0]) * _BLOCK[0], -(-T // _BLOCK[1]) * _BLOCK[1]
            s = s_mid[:, None] + (torch.arange(S, dtype=torch.float64) - 0.5 * (S - 1)) * hs
            t = t_mid[:, None] + (torch.arange(T, dtype=torch.float64) - 0.5 * (T - 1)) * ht
            sm, tm = s.abs().amax(1), t.abs().amax(1)
            rho2 = sm * sm + tm * tm
            err = (torch.sqrt((1 - rho2).clamp_min(0)) - torch.sqrt(1 - sm * sm) - torch.sqrt(1 - tm * tm) + 1).abs()
            worst, rho_max = max(worst, half_extent * float(err.max())), max(rho_max, float(rho2.max()))
            out.append((uc, e1, e2, s, t, hs, ht))
        if rho_max < 0.5 and worst <= _PATCH_PHASE_TOL:
            return out
        j += 1


def _patch_power(pos, a, k, uc, e1, e2, s, t) -> torch.Tensor:
    """|AF|^2 (float32) on the S x T lattices of P patches for B centred arrays -> (B, P, S, T).

    With zeta_i = k r_i . u_c, p_i = k r_i . e1 and q_i = k r_i . e2 (rad), element i's phase at (s, t) is
    zeta_i sqrt(1 - s^2 - t^2) + p_i s + q_i t, and with sqrt(1 - s^2 - t^2) ~ sqrt(1 - s^2) + sqrt(1 - t^2) - 1
    (error ~ zeta_i s^2 t^2 / 4, kept below ``_PATCH_PHASE_TOL`` by the patch size) it separates:
    AF(s, t) = sum_i [a_i e^{j(zeta_i + p_i s + zeta_i g(s))}] [e^{j(q_i t + zeta_i g(t))}], g(x) = sqrt(1 - x^2) - 1,
    one matrix product per patch: the trigonometry is N (S + T) per patch, not N S T.
    """
    zeta = k * torch.einsum("bnc,pc->bpn", pos, uc)
    zeta = zeta - 0.5 * (zeta.amax(-1, keepdim=True) + zeta.amin(-1, keepdim=True))  # a common phase
    base = torch.remainder(zeta + torch.angle(a).unsqueeze(1), 2 * math.pi)  # (B, P, N), float64 before the cast
    f32 = dict(dtype=torch.float32)
    zeta, base = zeta.to(**f32), base.to(**f32)
    p = (k * torch.einsum("bnc,pc->bpn", pos, e1)).to(**f32)
    q = (k * torch.einsum("bnc,pc->bpn", pos, e2)).to(**f32)
    s32, t32 = s.to(**f32), t.to(**f32)
    gs = (torch.sqrt(1 - s * s) - 1).to(**f32)  # (P, S)
    gt = (torch.sqrt(1 - t * t) - 1).to(**f32)
    ph_s = base.unsqueeze(-2) + p.unsqueeze(-2) * s32[None, :, :, None] + zeta.unsqueeze(-2) * gs[None, :, :, None]
    ph_t = q.unsqueeze(-1) * t32[None, :, None, :] + zeta.unsqueeze(-1) * gt[None, :, None, :]  # (B, P, N, T)
    amp = a.abs().to(**f32).repeat(1, 2)[:, None, None, :]  # (B, 1, 1, 2N)
    # the complex product as one real one: [Re A, Im A] @ [[Re B, Im B], [-Im B, Re B]] = [Re AF, Im AF]
    Ar = torch.cat([torch.cos(ph_s), torch.sin(ph_s)], -1) * amp  # (B, P, S, 2N)
    ct, st = torch.cos(ph_t), torch.sin(ph_t)
    Br = torch.cat([torch.cat([ct, st], -1), torch.cat([-st, ct], -1)], -2)  # (B, P, 2N, 2T)
    x = torch.matmul(Ar, Br)  # (B, P, S, 2T)
    T = t.shape[-1]
    x = x.square_()
    return x[..., :T] + x[..., T:]


def _block_max(p: torch.Tensor, bs: int, bt: int) -> torch.Tensor:
    """Max of p (..., S, T) over disjoint bs x bt blocks (S, T multiples of bs, bt) -> (..., S / bs, T / bt)."""
    q = p[..., 0::bs, :]
    for i in range(1, bs):
        q = torch.maximum(q, p[..., i::bs, :])
    r = q[..., 0::bt]
    for j in range(1, bt):
        r = torch.maximum(r, q[..., j::bt])
    return r


def _power_and_derivatives(pos, a, k, u):
    """|AF|^2 of arrays pos (M, N, 3) m, a (M, N) at directions u (M, 3), its gradient g (M, 2) and Hessian
    (hss, hst, htt) with respect to the orthographic coordinates (s, t) of ``tangent_basis(u)``, and that basis.

    With F = sum_i a_i e^{j phi_i}, phi_i(s, t) = k r_i . (sqrt(1 - s^2 - t^2) u + s e1 + t e2):
    P_s = 2 Re(F* F_s), P_ss = 2 Re(F* F_ss) + 2 |F_s|^2, ..., with phi_s = k r.e1, phi_ss = -k r.u.
    """
    e1, e2 = tangent_basis(u)
    zeta = k * torch.einsum("mnc,mc->mn", pos, u)
    pp = k * torch.einsum("mnc,mc->mn", pos, e1)
    qq = k * torch.einsum("mnc,mc->mn", pos, e2)
    w = a * torch.polar(torch.ones_like(zeta), zeta)  # (M, N)
    F = w.sum(-1)
    G1, G2 = (w * pp).sum(-1), (w * qq).sum(-1)
    Z = (w * zeta).sum(-1)
    H11, H12, H22 = (w * pp * pp).sum(-1), (w * pp * qq).sum(-1), (w * qq * qq).sum(-1)
    cF = F.conj()
    P = F.real.square() + F.imag.square()
    g = torch.stack([-2 * (cF * G1).imag, -2 * (cF * G2).imag], -1)
    hz = 2 * (cF * Z).imag
    hss = hz - 2 * (cF * H11).real + 2 * G1.abs().square()
    htt = hz - 2 * (cF * H22).real + 2 * G2.abs().square()
    hst = -2 * (cF * H12).real + 2 * (G1.conj() * G2).real
    return P, g, torch.stack([hss, hst, htt], -1), e1, e2


def _outside(u, u0, rad) -> torch.Tensor:
    """True where u (M, 3) is outside the main lobe of direction u0 (M, 3) and radii rad (M, C)."""
    return ~inside_mainlobe(u.unsqueeze(-2), u0, rad)[..., 0]


def _newton_ascent(pos, a, k, u, u0, rad, h, rounds: int):
    """Trust-region Newton ascent of |AF|^2 from each u (M, 3), outside the main lobe; one array
    pos (M, N, 3), a (M, N), u0 (M, 3), rad (M, C) per start. The trust radius starts at ``h`` (M,) rad
    (the lattice step) and never exceeds 4 h; a start stops once its radius falls below 1e-6 h
    (|AF|^2 then changes by ~1e-12 relative). -> (|AF|^2 (M,), u (M, 3))."""
    P, g, H, e1, e2 = _power_and_derivatives(pos, a, k, u)
    P = torch.where(_outside(u, u0, rad), P, torch.full_like(P, -1.0))
    delta = h.clone()
    for _ in range(int(rounds)):
        act = (delta > 1e-6 * h).nonzero()[:, 0]
        if act.numel() == 0:
            break
        ga, Ha, da, ua = g[act], H[act], delta[act], u[act]
        hss, hst, htt = Ha.unbind(-1)
        det = hss * htt - hst * hst
        concave = (hss < 0) & (det > 0)
        safe = torch.where(concave, det, torch.ones_like(det))
        newton = torch.stack([-(htt * ga[:, 0] - hst * ga[:, 1]) / safe,
                              -(-hst * ga[:, 0] + hss * ga[:, 1]) / safe], -1)
        ascent = ga / torch.linalg.norm(ga, dim=-1, keepdim=True).clamp_min(1e-300) * da[:, None]
        step = torch.where(concave[:, None], newton, ascent)
        norm = torch.linalg.norm(step, dim=-1)
        step = step * torch.where(norm > da, da / norm.clamp_min(1e-300), torch.ones_like(norm))[:, None]
        norm = torch.minimum(norm, da)
        c = torch.sqrt((1 - norm * norm).clamp_min(0))
        trial = c[:, None] * ua + step[:, :1] * e1[act] + step[:, 1:] * e2[act]
        trial = trial / torch.linalg.norm(trial, dim=-1, keepdim=True)
        Pt, gt, Ht, e1t, e2t = _power_and_derivatives(pos[act], a[act], k, trial)
        ok = (Pt > P[act]) & _outside(trial, u0[act], rad[act])
        okv = ok[:, None]
        u[act] = torch.where(okv, trial, ua)
        P[act] = torch.where(ok, Pt, P[act])
        g[act] = torch.where(okv, gt, ga)
        H[act] = torch.where(okv, Ht, Ha)
        e1[act], e2[act] = torch.where(okv, e1t, e1[act]), torch.where(okv, e2t, e2[act])
        delta[act] = torch.where(ok, torch.minimum(torch.maximum(2 * norm, da), 4 * h[act]), 0.25 * norm)
    return P, u


@dataclass
class RefinedSampler:
    """Lattice search bounded by the array's own geometry, then Newton refinement (evaluation-grade).

    1) Lattice. A lobe of an array whose rms extent along a tangent direction e is sigma_e (m) is
       about 1 / (k sigma_e) rad wide along e (k = 2 pi / lambda), so a lattice of step
       ``spacing`` / (k sigma_e) along e lands near the peak of every lobe. The sphere is covered by
       near-square tangent-plane patches (latitude bands about the arrays' thinnest principal axis,
       so the step can be coarser across the thin axis); on each patch |AF|^2 is one matrix product
       (``_patch_power``, single precision: only the ranking uses it). ``coarse_points``, if given,
       caps the step at sqrt(4 pi / coarse_points) rad as well (a density floor). The step is
       always <= 0.1 rad, so small arrays are still searched finely.
    2) Refinement. The maximum of each 2 x 4 block of the lattice outside the main lobe is a
       candidate; the ``top_k`` highest each climb to their peak by up to ``rounds`` trust-region
       Newton steps on the exact pattern (the input's precision; trust radius from one lattice
       step). A step is kept only if it raises |AF|^2 and stays outside the main lobe.

    ``chunk``: lattice directions evaluated at once (memory). The error against the brute-force
    ``DenseSampler`` is measured by ``python -m marl_vaa.bench.sidelobes``.
    """

    coarse_points: int | None = None
    top_k: int = 1024
    rounds: int = 40
    chunk: int = 1 << 21
    spacing: float = 1.0

    def __post_init__(self):
        if (self.coarse_points is not None and int(self.coarse_points) < 16) or int(self.top_k) < 1 \
                or int(self.rounds) < 1 or not float(self.spacing) > 0 or int(self.chunk) < 1:
            raise ValueError("RefinedSampler needs coarse_points None or >= 16, top_k >= 1, rounds >= 1, "
                             f"spacing > 0, chunk >= 1; got coarse_points={self.coarse_points!r}, "
                             f"top_k={self.top_k!r}, rounds={self.rounds!r}, spacing={self.spacing!r}, "
                             f"chunk={self.chunk!r}")

    def describe(self) -> str:
        floor = f", coarse_points={self.coarse_points}" if self.coarse_points is not None else ""
        return f"refined(spacing={self.spacing}{floor}, top_k={self.top_k}, rounds={self.rounds})"

    def search(self, positions, excitations, direction, wavelength, radius):
        """Max sidelobe power ratio (...,) and its direction (..., 3), outside the main lobe ``radius``."""
        batch = positions.shape[:-2]
        pos = positions.reshape(-1, *positions.shape[-2:])
        pos = pos - pos.mean(-2, keepdim=True)  # a common phase only: |AF| is unchanged
        a = excitations.reshape(-1, excitations.shape[-1])
        u0 = direction.reshape(-1, 3)
        B = pos.shape[0]
        rad = radius.reshape(B, -1)
        dev, dt = pos.device, pos.dtype
        k = 2 * math.pi / float(wavelength)
        pos64 = pos.detach().double().cpu()
        cov = pos64.transpose(-1, -2) @ pos64 / pos.shape[-2]
        max_step = 0.1 if self.coarse_points is None else min(0.1, math.sqrt(4 * math.pi / int(self.coarse_points)))
        groups = _sphere_patches(k * float(torch.linalg.norm(pos64, dim=-1).max()), cov, k, float(self.spacing),
                                 max_step, float(wavelength))
        K = int(self.top_k)
        bs, bt = _BLOCK
        cast = dict(dtype=dt, device=dev)
        # 1) lattice pass, patch block by patch block, keeping a running top-K of block maxima
        top_v = torch.full((B, 0), -1.0, dtype=torch.float32, device=dev)
        top_u = torch.zeros((B, 0, 3), **cast)
        top_h = torch.zeros((B, 0), **cast)
        for uc, e1, e2, s, t, hs, ht in groups:
            uc, e1, e2, s, t = (x.to(**cast) for x in (uc, e1, e2, s, t))
            n_patch, S, T = s.shape[0], s.shape[1], t.shape[1]
            # patches that may reach into the main lobe: their lattice directions get the exact test
            reach = torch.sqrt(s.abs().amax(1) ** 2 + t.abs().amax(1) ** 2).clamp_max(1).asin()
            near = (u0 @ uc.T) >= torch.cos((reach[None, :] + rad.amax(-1, keepdim=True)).clamp_max(math.pi)) - 1e-9
            per_block = max(1, int(self.chunk) // max(1, B * S * T))
            for p0 in range(0, n_patch, per_block):
                sl = slice(p0, min(p0 + per_block, n_patch))
                p = _patch_power(pos, a, k, uc[sl], e1[sl], e2[sl], s[sl], t[sl])  # (B, Pb, S, T)
                for b, j in near[:, sl].nonzero().tolist():
                    u = self._lattice_directions(uc[p0 + j], e1[p0 + j], e2[p0 + j], s[p0 + j], t[p0 + j])
                    inside = inside_mainlobe(u, u0[b], rad[b]).reshape(S, T)
                    p[b, j] = torch.where(inside, torch.full_like(p[b, j], -1.0), p[b, j])
                q = _block_max(p, bs, bt).reshape(B, -1)
                kk = min(K, q.shape[1])
                v, jb = q.topk(kk, dim=1)
                # the lattice point of each chosen block's maximum
                nb = (S // bs) * (T // bt)
                jp, rem = jb // nb, jb % nb
                r0, c0 = (rem // (T // bt)) * bs, (rem % (T // bt)) * bt
                ds = torch.arange(bs, device=dev).repeat_interleave(bt)
                dc = torch.arange(bt, device=dev).repeat(bs)
                si, ti = r0[..., None] + ds, c0[..., None] + dc  # (B, kk, bs * bt)
                flat = (jp[..., None] * S + si) * T + ti
                w = torch.gather(p.reshape(B, -1), 1, flat.reshape(B, -1)).reshape(B, kk, -1).argmax(-1, keepdim=True)
                si, ti, jp = torch.gather(si, 2, w)[..., 0], torch.gather(ti, 2, w)[..., 0], jp + p0
                ss, tt = s[jp, si], t[jp, ti]
                cu = torch.sqrt((1 - ss * ss - tt * tt).clamp_min(0))
                u = cu[..., None] * uc[jp] + ss[..., None] * e1[jp] + tt[..., None] * e2[jp]
                v_all = torch.cat([top_v, v], 1)
                top_v, j = v_all.topk(min(K, v_all.shape[1]), dim=1)
                top_u = torch.gather(torch.cat([top_u, u], 1), 1, j[..., None].expand(-1, -1, 3))
                top_h = torch.gather(torch.cat([top_h, torch.full_like(v, min(hs, ht), dtype=dt)], 1), 1, j)
        top_u = top_u / torch.linalg.norm(top_u, dim=-1, keepdim=True)
        # 2) trust-region Newton on the exact pattern
        Kc = top_u.shape[1]
        bi = torch.arange(B, device=dev).repeat_interleave(Kc)
        best_p, best_u = _newton_ascent(pos[bi], a[bi], k, top_u.reshape(-1, 3), u0[bi], rad[bi], top_h.reshape(-1),
                                        int(self.rounds))
        p_main = _power(pos, a, u0.unsqueeze(-2), wavelength)[:, 0]
        val, arg = best_p.reshape(B, Kc).max(-1)
        where = best_u.reshape(B, Kc, 3)[torch.arange(B, device=dev), arg]
        return (val / p_main).reshape(batch), where.reshape(*batch, 3)

    @staticmethod
    def _lattice_directions(uc, e1, e2, s, t) -> torch.Tensor:
        S_, T_ = torch.meshgrid(s, t, indexing="ij")
        c = torch.sqrt((1 - S_ * S_ - T_ * T_).clamp_min(0))
        return (c[..., None] * uc + S_[..., None] * e1 + T_[..., None] * e2).reshape(-1, 3)


SamplerLike = Union[str, _FixedSampler, "RefinedSampler", "DenseSampler"]
#: every sampler by name; the fixed ones (a set of directions, ``directions()``) can drive the simulator core
SAMPLERS = {"fibonacci": FibonacciSampler, "grid": GridSampler, "refined": RefinedSampler}
SAMPLER_NAMES = tuple(SAMPLERS)
FIXED_SAMPLER_NAMES = tuple(n for n, c in SAMPLERS.items() if issubclass(c, _FixedSampler))


def make_sampler(sampler: SamplerLike = "fibonacci", **params):
    """A sampler from its name (``"fibonacci"``, ``"grid"``, ``"refined"``) and parameters, or as given."""
    if not isinstance(sampler, str):
        if params:
            raise ValueError("sampler parameters can only be given with a sampler name")
        return sampler
    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}; allowed: {', '.join(SAMPLER_NAMES)}")
    return SAMPLERS[sampler](**params)


@numpy_in_numpy_out
def max_sidelobe_level(positions, excitations, direction, wavelength: float, sampler: SamplerLike = "fibonacci",
                       mainlobe=None, return_direction: bool = False):
    """Maximum sidelobe level M in dB (...), relative to the power toward ``direction``.

    ``sampler``: name or sampler object (see module doc). ``mainlobe``: None for the first-null
    cone (default), or a half-angle in radians. With ``return_direction`` also returns the
    direction (..., 3) of the highest sidelobe found.
    """
    a = as_tensor(excitations, like=positions, complex_=True)
    u0 = as_tensor(direction, like=positions)
    u0 = u0.expand(*positions.shape[:-2], 3)
    if mainlobe is None:
        radius = mainlobe_radius(positions, a, u0, wavelength)
    else:
        if not float(mainlobe) >= 0:
            raise ValueError(f"mainlobe must be None or an angle >= 0 rad, got {mainlobe!r}")
        radius = torch.full((*positions.shape[:-2], 1), float(mainlobe), dtype=positions.dtype, device=positions.device)
    ratio, where = make_sampler(sampler).search(positions, a, u0, wavelength, radius)
    m_db = 10.0 * torch.log10(ratio.clamp_min(1e-30))
    return (m_db, where) if return_direction else m_db
