"""Maximum sidelobe level M and the samplers that measure it.

M = 10 log10( max_{u outside the main lobe} |AF(u)|^2 / |AF(u0)|^2 ) in dB. M depends on how the
sphere is searched (PHYSICS.md: a 1-degree grid cannot resolve the 2-5 mrad lobes of a 50 m
aperture at 0.1 m), so every M the project reports names the sampler that measured it:

- ``FibonacciSampler(n_points)``: a fixed, near-uniform set of directions (cheap; training).
  Give it a ``seed`` to rotate the lattice randomly: a held-out set of directions.
- ``GridSampler(step_deg)``: the paper's theta-phi grid.
- ``RefinedSampler(...)``: a dense Fibonacci pass whose best candidates are then climbed to their
  local peak by a shrinking pattern search in the tangent plane (evaluation). Its error against a
  brute-force dense reference is measured by ``python -m marl_vaa.bench.sidelobes``.

The main lobe is explicit: ``mainlobe=None`` excludes the region around u0 bounded by the first
null along 16 azimuthal cuts through the beam (interpolated in azimuth); a float excludes a cone
of that half-angle (radians).
"""

from __future__ import annotations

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
class RefinedSampler:
    """Dense Fibonacci pass, then local refinement of its ``top_k`` best directions.

    Each candidate climbs to its local peak by a 3x3 pattern search in the tangent plane whose step
    starts at half the coarse spacing and halves whenever no neighbour is higher, ``rounds`` times.
    Directions inside the main lobe are never accepted.
    """

    coarse_points: int = 1 << 22
    top_k: int = 1024
    rounds: int = 40
    chunk: int = 1 << 15

    def __post_init__(self):
        if int(self.coarse_points) < 16 or int(self.top_k) < 1 or int(self.rounds) < 1:
            raise ValueError("RefinedSampler needs coarse_points >= 16, top_k >= 1, rounds >= 1; got "
                             f"{self.coarse_points!r}, {self.top_k!r}, {self.rounds!r}")

    def describe(self) -> str:
        return f"refined(coarse_points={self.coarse_points}, top_k={self.top_k}, rounds={self.rounds})"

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


SamplerLike = Union[str, _FixedSampler, RefinedSampler]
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
