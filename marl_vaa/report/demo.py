"""The demo's figure: the beam around the base station before the wind and after it, per weighting."""

from __future__ import annotations

from pathlib import Path

from .plots import beam_image, offscreen_pyplot


def beam_panels_figure(panels: list, path: Path, title: str = "") -> None:
    """One beam image per panel, side by side, one colour scale. ``panels``: [(title, offsets (rad),
    pattern_dB, D_dB, t_s)] as ``physics.pattern.beam_window`` gives them; each panel names its D and time."""
    plt = offscreen_pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(3.8 * len(panels), 4.0), dpi=90, squeeze=False)
    im = None
    for ax, (name, off, pat, d_db, t_s) in zip(axes[0], panels):
        im = beam_image(ax, off, pat, f"{name}\nD {d_db:.2f} dB at t = {t_s:.1f} s")
    for ax in axes[0, 1:]:
        ax.set_ylabel("")
    fig.colorbar(im, ax=axes[0].tolist(), fraction=0.02, label="power rel. full coherence (dB)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
