"""Array factor, steering and exact directivity of a virtual antenna array of isotropic elements.

Conventions: positions in metres, shape (..., N, 3); complex excitations (..., N); unit direction
vectors (..., 3) or (..., P, 3); wavelength in metres. All functions are batched over leading
dimensions and accept torch tensors (any device) or numpy arrays (computed in float64).
"""

from __future__ import annotations

import functools
import math
from typing import Optional

import torch

from ._backend import as_tensor, complex_dtype, numpy_in_numpy_out

__all__ = [
    "wavenumber",
    "array_factor",
    "steering_phases",
    "phase_errors",
    "hold_phase_errors",
    "hold_phasor",
    "rotate_phasor",
    "coupling_matrix",
    "pair_distances",
    "sinc_kd",
    "directivity",
    "directivity_quadrature",
    "to_db",
    "from_db",
]


def wavenumber(wavelength: float) -> float:
    """Free-space wavenumber k = 2*pi/lambda (rad/m) for a wavelength in metres."""
    if not wavelength > 0:
        raise ValueError(f"wavelength must be > 0 metres, got {wavelength!r}")
    return 2.0 * math.pi / float(wavelength)


def to_db(x):
    """10*log10 of a linear power ratio (tensor or float)."""
    if isinstance(x, torch.Tensor):
        return 10.0 * torch.log10(x)
    return 10.0 * math.log10(x)


def from_db(x):
    """Linear power ratio from decibels."""
    if isinstance(x, torch.Tensor):
        return torch.pow(10.0, x / 10.0)
    return 10.0 ** (x / 10.0)


@numpy_in_numpy_out
def array_factor(positions, excitations, directions, wavelength: float):
    """Complex array factor AF(u) = sum_i a_i exp(j k r_i . u).

    positions (..., N, 3) m, excitations complex (..., N), directions (..., P, 3) unit vectors
    -> complex (..., P). Leading dimensions broadcast.
    """
    k = wavenumber(wavelength)
    a = as_tensor(excitations, like=positions, complex_=True)
    u = as_tensor(directions, like=positions)
    phase = k * torch.matmul(positions, u.transpose(-1, -2))  # (..., N, P)
    field = torch.polar(torch.ones_like(phase), phase)
    return torch.matmul(a.unsqueeze(-2), field).squeeze(-2)


@numpy_in_numpy_out
def steering_phases(positions, direction, wavelength: float, reference=None):
    """Phases (rad) that co-phase the array toward ``direction``: phase_i = -k (r_i - r_ref) . u0.

    positions (..., N, 3) m, direction (..., 3) unit vector -> (..., N). ``reference`` (..., 3) m
    is the phase centre (None: the origin); it only adds a common phase, which leaves |AF|
    unchanged. The project calibrates these once, from the initial positions with the initial
    centroid as phase centre, and never re-computes them (docs/model.md, section 1; the paper's calibration).
    """
    k = wavenumber(wavelength)
    u0 = as_tensor(direction, like=positions)
    rel = positions if reference is None else positions - as_tensor(reference, like=positions).unsqueeze(-2)
    return -k * torch.einsum("...nc,...c->...n", rel, u0)


@numpy_in_numpy_out
def phase_errors(positions, phases, direction, wavelength: float, reference=None):
    """Phase offset (rad, wrapped to (-pi, pi]) of each element's field at ``direction``.

    delta_i = phase_i + k (r_i - r_ref) . u0, with r_ref the point ``reference`` (..., 3) m or, if
    None, the origin. Co-phased elements have delta_i = 0; |AF(u0)| = |sum_i w_i exp(j delta_i)|.
    """
    k = wavenumber(wavelength)
    u0 = as_tensor(direction, like=positions)
    phases = as_tensor(phases, like=positions)
    rel = positions if reference is None else positions - as_tensor(reference, like=positions).unsqueeze(-2)
    delta = phases + k * torch.einsum("...nc,...c->...n", rel, u0)
    return torch.remainder(delta + math.pi, 2 * math.pi) - math.pi


def hold_phase_errors(path: torch.Tensor, phases: torch.Tensor, bs: torch.Tensor, wavelength: float) -> torch.Tensor:
    """True delta_ik (rad, not wrapped) [B, K, N] at positions ``path`` [B, K, N, 3] (m), calibrated ``phases``
    [B, N] rad, phase centre the centroid at each point, BS at ``bs`` [3] (m)."""
    c = path.mean(-2)
    d = bs - c
    u0 = d / d.norm(dim=-1, keepdim=True)
    return phases.unsqueeze(1) + wavenumber(wavelength) * torch.einsum("bknc,bkc->bkn", path - c.unsqueeze(-2), u0)


def hold_phasor(delta: torch.Tensor, a: Optional[torch.Tensor] = None, rotate: bool = False) -> torch.Tensor:
    """Each element's phasor over a hold, z_i = sum_k a_k exp(j delta_ik), as (Re, Im) [B, N, 2]: ``delta``
    [B, K, N] rad, point weights ``a`` [K] (sum 1; None: 1/K). ``rotate``: z_i exp(-j psi), psi = arg sum_i z_i
    (the phase of the swarm's mean phasor over the hold). max(0, Re) is the clairvoyant local (unrotated) or
    consensus (rotated) weight (docs/policies.md)."""
    if a is None:
        re, im = torch.cos(delta).mean(1), torch.sin(delta).mean(1)
    else:
        a = a.to(delta.dtype)
        re = torch.einsum("bkn,k->bn", torch.cos(delta), a)
        im = torch.einsum("bkn,k->bn", torch.sin(delta), a)
    z = torch.stack([re, im], -1)
    if rotate:
        z = rotate_phasor(z, torch.atan2(im.sum(-1), re.sum(-1)).unsqueeze(-1))
    return z


def rotate_phasor(z: torch.Tensor, psi: torch.Tensor) -> torch.Tensor:
    """z exp(-j psi) as (Re, Im) [..., 2] for z as (Re, Im) [..., 2] and psi [...] rad (broadcast)."""
    c, s = torch.cos(psi), torch.sin(psi)
    return torch.stack([z[..., 0] * c + z[..., 1] * s, z[..., 1] * c - z[..., 0] * s], -1)


@numpy_in_numpy_out
def coupling_matrix(positions, wavelength: float):
    """Sphere-integrated coupling S_ij = sinc(k |r_i - r_j|) = sin(x)/x, shape (..., N, N).

    The exact identity: integral over the sphere of |AF|^2 dOmega = 4 pi a^H S a.
    """
    return sinc_kd(pair_distances(positions), wavenumber(wavelength))


def pair_distances(positions: torch.Tensor) -> torch.Tensor:
    """|r_i - r_j| (m) [..., N, N] of positions [..., N, 3] (m), computed exactly (no Gram-matrix shortcut)."""
    if positions.dim() == 2:
        return pair_distances(positions.unsqueeze(0))[0]
    lead = positions.shape[:-2]
    flat = positions.reshape(-1, *positions.shape[-2:])
    d = torch.cdist(flat, flat, compute_mode="donot_use_mm_for_euclid_dist")
    return d.reshape(*lead, *d.shape[-2:])


def sinc_kd(d: torch.Tensor, k: float) -> torch.Tensor:
    """sin(k d) / (k d) (1 at d = 0) for distances ``d`` (m) and wavenumber ``k`` (rad/m): the coupling term."""
    x = k * d
    return torch.where(x > 0, torch.sin(x) / x.clamp_min(1e-30), torch.ones_like(x))


@functools.lru_cache(maxsize=8)
def _gauss_legendre(n: int):
    """Gauss-Legendre nodes and weights on [-1, 1] (cached: computing them is O(n^2) or worse)."""
    import numpy as np

    return np.polynomial.legendre.leggauss(n)


def _hemisphere_coupling(positions: torch.Tensor, wavelength: float) -> torch.Tensor:
    """H_ij / (4 pi), H_ij = integral over the upper hemisphere (u_z >= 0) of exp(j k (r_i - r_j) . u).

    Exact 1-D form: H = 2 pi int_0^1 J0(k rho sqrt(1 - mu^2)) exp(j k dz mu) dmu, by Gauss-Legendre
    quadrature with enough nodes for the largest separation. Returns a complex (..., N, N) matrix.
    """
    k = wavenumber(wavelength)
    diff = positions.unsqueeze(-2) - positions.unsqueeze(-3)  # r_i - r_j
    rho = torch.linalg.norm(diff[..., :2], dim=-1)
    dz = diff[..., 2]
    kmax = float(k * torch.linalg.norm(diff, dim=-1).max().item()) if diff.numel() else 0.0
    n_nodes = int(min(200_000, 512 * math.ceil((math.ceil(0.6 * kmax) + 64) / 512)))  # multiple of 512: cache hits
    x, wq = _gauss_legendre(n_nodes)
    mu = torch.as_tensor((x + 1.0) / 2.0, dtype=positions.dtype, device=positions.device)
    wq = torch.as_tensor(wq / 2.0, dtype=positions.dtype, device=positions.device)
    out = torch.zeros(rho.shape, dtype=complex_dtype(positions.dtype), device=positions.device)
    chunk = max(1, 2_000_000 // max(1, rho.numel()))
    for s in range(0, n_nodes, chunk):
        m = mu[s : s + chunk]
        j0 = torch.special.bessel_j0(k * rho.unsqueeze(-1) * torch.sqrt(1 - m * m))
        ph = k * dz.unsqueeze(-1) * m
        out = out + torch.sum(wq[s : s + chunk] * j0 * torch.polar(torch.ones_like(ph), ph), dim=-1)
    return out / 2.0  # 2 pi * integral / (4 pi)


@numpy_in_numpy_out
def directivity(positions, excitations, direction, wavelength: float, domain: str = "sphere"):
    """Directivity (linear) toward ``direction`` of isotropic elements.

    ``domain="sphere"`` (default, physical): exact closed form D = |AF(u0)|^2 / (a^H S a) with the
    sinc coupling matrix S, no quadrature. ``domain="upper_hemisphere"``: the paper's convention of
    normalising by the power radiated into the upper hemisphere only (u_z >= 0); it reads about
    +3 dB high and is offered only to reproduce the paper's figures. Returns (...).
    """
    a = as_tensor(excitations, like=positions, complex_=True)
    u0 = as_tensor(direction, like=positions)
    af0 = array_factor(positions, a, u0.unsqueeze(-2), wavelength)[..., 0]
    if domain == "sphere":
        c = coupling_matrix(positions, wavelength).to(a.dtype)
    elif domain == "upper_hemisphere":
        c = _hemisphere_coupling(positions, wavelength)
    else:
        raise ValueError(f"domain must be 'sphere' or 'upper_hemisphere', got {domain!r}")
    # integral of P over the domain / (4 pi) = sum_ij a_i conj(a_j) C(r_i - r_j)
    denom = torch.einsum("...i,...ij,...j->...", a, c, a.conj()).real
    num = af0.abs().square()
    # an all-zero excitation radiates nothing: report D = 0 rather than 0/0
    return torch.where(denom > 0, num / denom.clamp_min(torch.finfo(denom.dtype).tiny), torch.zeros_like(num))


@numpy_in_numpy_out
def directivity_quadrature(
    positions, excitations, direction, wavelength: float, step_deg: float = 1.0, domain: str = "sphere"
):
    """Directivity by midpoint theta-phi quadrature of |AF|^2 (test reference, not for training).

    step_deg is the grid step in degrees; domain "sphere" or "upper_hemisphere" (theta <= 90 deg,
    theta measured from the zenith +z). Returns linear D (...).
    """
    a = as_tensor(excitations, like=positions, complex_=True)
    u0 = as_tensor(direction, like=positions)
    theta_max = math.pi if domain == "sphere" else math.pi / 2
    if domain not in ("sphere", "upper_hemisphere"):
        raise ValueError(f"domain must be 'sphere' or 'upper_hemisphere', got {domain!r}")
    h = math.radians(step_deg)
    nt, nph = int(round(theta_max / h)), int(round(2 * math.pi / h))
    th = (torch.arange(nt, dtype=positions.dtype, device=positions.device) + 0.5) * (theta_max / nt)
    ph = (torch.arange(nph, dtype=positions.dtype, device=positions.device) + 0.5) * (2 * math.pi / nph)
    T, PH = torch.meshgrid(th, ph, indexing="ij")
    u = torch.stack([torch.sin(T) * torch.cos(PH), torch.sin(T) * torch.sin(PH), torch.cos(T)], -1).reshape(-1, 3)
    dA = (torch.sin(T) * (theta_max / nt) * (2 * math.pi / nph)).reshape(-1)
    total = torch.zeros(positions.shape[:-2], dtype=positions.dtype, device=positions.device)
    for s in range(0, u.shape[0], 8192):
        p = array_factor(positions, a, u[s : s + 8192], wavelength).abs().square()
        total = total + (p * dA[s : s + 8192]).sum(-1)
    af0 = array_factor(positions, a, u0.unsqueeze(-2), wavelength)[..., 0]
    return 4 * math.pi * af0.abs().square() / total
