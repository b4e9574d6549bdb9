"""The beam pattern in a small angular window around the base-station direction (docs/model.md section 2)."""

from __future__ import annotations

import numpy as np
import torch

from .array import array_factor
from .sidelobes import tangent_basis


def beam_window(core, env: int = 0, half_width: float = 0.02, n: int = 121, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Normalised power (dB) on an ``n`` x ``n`` grid of angular offsets around the BS direction.

    ``core`` is any object with ``positions`` [B, N, 3] (m), ``phases`` [B, N] (rad), ``weights`` [B, N],
    ``bs`` [3] (m) and ``config.wavelength`` (m), such as a ``SwarmCore``. ``half_width`` (rad) is the
    window's half size; ``weights`` [N] replaces the core's weights of env ``env``.
    Returns (offsets (n,) in rad, pattern_dB (n, n)), the power relative to the coherent sum of the
    weights (0 dB = full coherence), computed in float64 on the core's device, returned on the CPU.
    """
    pos = core.positions[env].double()
    c = pos.mean(0)
    u0 = core.bs.double() - c
    u0 = u0 / u0.norm()
    e1, e2 = tangent_basis(u0)
    off = torch.linspace(-half_width, half_width, n, dtype=torch.float64, device=pos.device)
    A, Bg = torch.meshgrid(off, off, indexing="ij")
    u = u0 + A[..., None] * e1 + Bg[..., None] * e2
    u = (u / u.norm(dim=-1, keepdim=True)).reshape(-1, 3)
    w = (core.weights[env] if weights is None else weights).double()
    a = torch.polar(w, core.phases[env].double())
    p = array_factor(pos - c, a, u, core.config.wavelength).abs().square().reshape(n, n)
    ref = w.sum().square().clamp_min(1e-30)
    return off.cpu().numpy(), (10 * torch.log10(p / ref + 1e-12)).cpu().numpy()
