"""The largest sidelobe power on a fixed sampler as one compiled kernel (``sidelobe_kernel: compiled``).

The eager measurement (:meth:`BeamMeter.sample_power`) writes the element phases toward every direction,
their cos and sin ([B, N, P/2] tensors) and the pattern [B, P] to memory and reads them back in several
kernels. Written as element-wise operations and reductions, the same sum is one loop that torch.compile
(inductor) fuses: for each env and direction it forms k r_n . u, its sin and cos, accumulates the four
weighted sums over the N elements and keeps the running maximum outside the main lobe, never storing
the intermediate tensors. The result equals the eager one up to float rounding (the order of the sum
over the elements differs; tests/test_fused.py bounds it).

Needs what torch.compile needs on the device: a C++ compiler on the CPU, Triton on a GPU.
"""

from __future__ import annotations

from typing import Callable

import torch

KERNEL_NAMES = ("eager", "compiled")


#: up to this many elements the sum over them is written out term by term (one pass over the directions,
#: nothing stored per element: fastest, but the compile time grows with N); above it, a reduction
UNROLL_MAX_N = 16


def _theta(rel: torch.Tensor, kU: torch.Tensor) -> torch.Tensor:
    """k r . u (rad): [B, H] for one element's ``rel`` [B, 3], [B, N, H] for ``rel`` [B, N, 3]."""
    return rel[..., 0, None] * kU[0] + rel[..., 1, None] * kU[1] + rel[..., 2, None] * kU[2]


def _element_sums(rel: torch.Tensor, kU: torch.Tensor, a: torch.Tensor, b: torch.Tensor):
    """(sum a cos, sum b cos, sum a sin, sum b sin) [B, H] over the elements of theta = k r . u, for
    per-element coefficients ``a``, ``b`` [B, N]."""
    N = rel.shape[1]
    if N > UNROLL_MAX_N:
        theta = _theta(rel, kU)  # [B, N, H]
        c, s = torch.cos(theta), torch.sin(theta)
        a, b = a.unsqueeze(-1), b.unsqueeze(-1)
        return (a * c).sum(1), (b * c).sum(1), (a * s).sum(1), (b * s).sum(1)
    sums = None
    for n in range(N):
        theta = _theta(rel[:, n], kU)
        c, s = torch.cos(theta), torch.sin(theta)
        an, bn = a[:, n, None], b[:, n, None]
        terms = (an * c, bn * c, an * s, bn * s)
        sums = terms if sums is None else tuple(x + y for x, y in zip(sums, terms))
    return sums


def _antipodal_max(rel: torch.Tensor, kU: torch.Tensor, wc: torch.Tensor, ws: torch.Tensor,
                   inside: torch.Tensor) -> torch.Tensor:
    """max |AF|^2 [B] over u and -u outside the main lobe; ``kU`` = k u over the first half [3, H] (rad/m)."""
    H = kU.shape[1]
    cc, sc, cs, ss = _element_sums(rel, kU, wc, ws)  # [B, H]
    # AF(+-u) = sum (wc + j ws)(cos theta +- j sin theta)
    plus = (cc - ss) ** 2 + (cs + sc) ** 2
    minus = (cc + ss) ** 2 + (sc - cs) ** 2
    plus = torch.where(inside[:, :H], torch.zeros_like(plus), plus)
    minus = torch.where(inside[:, H:], torch.zeros_like(minus), minus)
    return torch.maximum(plus.amax(-1), minus.amax(-1))


def _plain_max(rel: torch.Tensor, kU: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor,
               inside: torch.Tensor) -> torch.Tensor:
    """max |AF|^2 [B] over the directions outside the main lobe; ``kU`` = k u [3, P] (rad/m)."""
    # AF(u) = sum w e^{j (phase + theta)} = sum (wc + j ws)(cos theta + j sin theta)
    cc, sc, cs, ss = _element_sums(rel, kU, weights * torch.cos(phases), weights * torch.sin(phases))
    power = (cc - ss) ** 2 + (cs + sc) ** 2
    return torch.where(inside, torch.zeros_like(power), power).amax(-1)


_COMPILED: dict[str, Callable] = {}
#: torch.compile keeps one graph per swarm size (the sum over N <= UNROLL_MAX_N elements is written out), batch
#: shape, dtype, device and gradient mode; torch's default of 8 per function is reached by a sweep over N. Past
#: this many the call runs the same Python function without compiling (same M, slower) instead of failing.
RECOMPILE_LIMIT = 64


def _compiled(name: str, fn: Callable) -> Callable:
    if name not in _COMPILED:
        _COMPILED[name] = torch.compile(fn)
    return _COMPILED[name]


def sidelobe_max(rel: torch.Tensor, kU: torch.Tensor, phases: torch.Tensor, weights: torch.Tensor,
                 inside: torch.Tensor, antipodal: bool) -> torch.Tensor:
    """Largest |AF|^2 [B] (linear, element-power units) outside the main lobe, by one compiled kernel.

    Args:
        rel: element positions relative to the centroid [B, N, 3] (m).
        kU: wavenumber times the sampler's directions [3, P] (rad/m); for an antipodal sampler only the
            first half [3, P/2], the second half being their antipodes.
        phases: calibrated element phases [B, N] (rad).
        weights: excitation amplitudes [B, N] (linear).
        inside: [B, P] bool, directions inside the main lobe (excluded).
        antipodal: the sampler's layout.
    """
    P = kU.shape[1] * (2 if antipodal else 1)
    if inside.shape != (rel.shape[0], P):
        raise ValueError(f"inside must have shape {(rel.shape[0], P)} (envs, sampler directions), got "
                         f"{tuple(inside.shape)}")
    try:
        with torch._dynamo.config.patch(recompile_limit=RECOMPILE_LIMIT):
            if antipodal:
                return _compiled("antipodal", _antipodal_max)(rel, kU, weights * torch.cos(phases),
                                                              weights * torch.sin(phases), inside)
            return _compiled("plain", _plain_max)(rel, kU, phases, weights, inside)
    except (ImportError, OSError, *_toolchain_errors()) as e:  # the compiler or Triton is missing or failed
        raise RuntimeError(f"sidelobe_kernel: compiled could not compile its kernel on {rel.device} "
                           f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); it needs "
                           "torch.compile's toolchain (a C++ compiler on the CPU, Triton on a GPU); "
                           "use sidelobe_kernel: eager") from e


def _toolchain_errors() -> tuple:
    """torch.compile's errors for a backend that could not build the kernel (names as in torch 2.x)."""
    from torch._dynamo.exc import BackendCompilerFailed

    errors = [BackendCompilerFailed]
    try:
        from torch._inductor.exc import InductorError

        errors.append(InductorError)
    except ImportError:  # older torch
        pass
    return tuple(errors)
