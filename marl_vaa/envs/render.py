"""Rendering of a swarm and its beam around the base station (matplotlib, rgb_array)."""

from __future__ import annotations

import numpy as np
import torch


def beam_window(core, env: int = 0, half_width: float = 0.02, n: int = 121, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Normalised power (dB) on an n x n grid of angular offsets (rad) around the BS direction.

    Returns (offsets (n,), pattern_dB (n, n)) for env ``env``, relative to the coherent maximum.
    """
    from ..physics import array_factor, tangent_basis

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


def offscreen_pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (PNG output; no display needed). An
    already chosen backend is kept (``force=False``): saving figures works with any of them."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def render_rgb(core, env: int = 0) -> np.ndarray:
    """An RGB image (H, W, 3) uint8: the swarm's displacement (left) and the beam around the BS (right)."""
    plt = offscreen_pyplot()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(8, 3.6), dpi=80)
    p0 = core.init_positions[env].cpu().numpy()
    p = core.positions[env].cpu().numpy()
    w = core.weights[env].cpu().numpy()
    ax0.scatter(p0[:, 0], p0[:, 1], s=18, facecolors="none", edgecolors="grey", label="start")
    sc = ax0.scatter(p[:, 0], p[:, 1], c=w, cmap="viridis", vmin=0, vmax=1, s=22, label="now (colour = weight)")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    ax0.set_title(f"swarm, t = {float(core.t[env]):.1f} s")
    ax0.legend(fontsize=6, loc="upper right")
    fig.colorbar(sc, ax=ax0, fraction=0.046)
    off, pat = beam_window(core, env)
    im = ax1.imshow(pat.T, origin="lower", extent=[off[0] * 1e3, off[-1] * 1e3, off[0] * 1e3, off[-1] * 1e3],
                    vmin=-30, vmax=0, cmap="magma")
    m = core.metrics
    ax1.set_title(f"beam at BS: D {float(m.D_dB[env]):.1f} dB, M {float(m.M_dB[env]):.1f} dB", fontsize=9)
    ax1.set_xlabel("offset (mrad)")
    ax1.plot([0], [0], "c+", ms=10)
    fig.colorbar(im, ax=ax1, fraction=0.046, label="dB rel. coherent")
    fig.tight_layout()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img
