"""matplotlib helpers on plain numbers: the off-screen backend, colours, the one training-curve plot,
the beam image around the base station and the swarm frame of ``env.render()``.

Nothing here imports the rest of the package: every function takes arrays, lists of dicts or
numbers, so the faces (``render()``), the quickstart, the training study and the comparison all
draw the same way.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

# the training-curve quantities, their axis labels and which way is better
CURVE_LABELS = {
    "reward_mean": "reward per step (higher is better)",
    "D_dB": "D toward the BS (dB, higher is better)",
    "M_dB": "M, training sampler (dB, lower is better)",
    "recovery_fraction": "recovery fraction (static 0, oracle 1)",
    "entropy": "policy entropy (nats per action)",
    "approx_kl": "approx. KL per update",
    "explained_variance": "critic explained variance",
    "action_std": "mean per-weight action std",
}
X_LABELS = {"env_steps": "env steps", "wall_time_s": "wall time (s)"}
BEAM_OFFSET_LABEL = "angular offset from the BS direction (mrad)"


def _thousands(value: float, _pos=None) -> str:
    """An env-step axis tick: 0, 500, 50k, 1.5M."""
    v = abs(value)
    if v >= 1e6:
        return f"{value / 1e6:g}M"
    return f"{value / 1e3:g}k" if v >= 1e3 else f"{value:g}"


def offscreen_pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (PNG output; no display needed). An
    already chosen backend is kept (``force=False``): saving figures works with any of them."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def colours(names: Sequence[str]) -> dict:
    """A distinct tab10 colour per name, in order."""
    cmap = offscreen_pyplot().get_cmap("tab10")
    return {n: cmap(i % 10) for i, n in enumerate(names)}


LINE_STYLES = ("-", "--", ":", "-.")


def series_styles(names: Sequence[str], groups: Optional[Sequence[Sequence[str]]] = None,
                  fixed: Optional[dict] = None) -> dict:
    """{name: (colour, line style, hollow)} so that no two series of one plot look the same: a tab10 colour
    per name in order; past ten names the colours repeat with the next line style (and hollow markers).
    ``groups``: lists of names that each restart the colours with their own line style (names in no group
    follow, as one more group); ``fixed``: {name: colour} drawn dashed with that colour (such as references)."""
    fixed = dict(fixed or {})
    rest = [n for n in names if n not in fixed and not any(n in g for g in (groups or []))]
    out, block = {}, 0
    for g in [list(g) for g in (groups or [])] + [rest]:
        g = [n for n in g if n in names and n not in fixed and n not in out]
        col = colours(g)
        for i, n in enumerate(g):
            b = block + i // 10
            out[n] = (col[n], LINE_STYLES[b % len(LINE_STYLES)], bool(b % 2))
        block += max(1, -(-len(g) // 10)) if g else 0
    out.update({n: (c, "--", False) for n, c in fixed.items() if n in names})
    return {n: out[n] for n in names}


def rolling_mean(values: Sequence[float], window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` finite values at each point (nan where there are none yet)."""
    v = np.asarray(values, dtype=float)
    out = np.full(v.shape, np.nan)
    for i in range(len(v)):
        seg = v[max(0, i - window + 1): i + 1]
        seg = seg[np.isfinite(seg)]
        if seg.size:
            out[i] = seg.mean()
    return out


def default_window(n_points: int) -> int:
    """Rolling-mean window (progress rows) for a curve of ``n_points``: about a twentieth of it, 1 to 50."""
    return int(min(50, max(1, n_points // 20)))


def draw_training_curves(axes, curves: dict, keys: Sequence[str] = ("reward_mean", "D_dB", "M_dB"),
                         x: str = "env_steps", window: Optional[int] = None,
                         references: Optional[dict] = None, seed_mean: bool = False) -> bool:
    """Draw training curves on ``axes`` (one per key): the raw progress rows thin and faint, their
    rolling mean bold (the training wind is drawn anew each episode, so the raw curve is noisy).

    ``curves``: {label: [rows, ...]} with one list of progress rows (dicts, ``runio.read_progress``) per
    run (one per seed). ``x``: ``env_steps`` or ``wall_time_s``. ``references``: {label: D_dB} drawn as
    dashed horizontal lines on the ``D_dB`` axis. ``seed_mean``: one bold line per label, the mean over
    its runs of their rolling means (on the longest run's x values), each run's rolling mean thin and
    faint (no raw rows): readable with many seeds. Returns True when at least one curve was drawn.
    """
    sty = series_styles(list(curves) + list(references or {}))
    col = {k: v[0] for k, v in sty.items()}
    drawn = False
    for label, runs in curves.items():
        smooth = []  # (x values, {key: rolling mean}) per run
        for i, rows in enumerate(runs):
            if not rows:
                continue
            xs = np.array([r.get(x, float("nan")) for r in rows], dtype=float)
            if x == "wall_time_s":
                xs = xs / 60.0
            w = window or default_window(len(rows))
            sm = {}
            for ax, k in zip(axes, keys):
                y = [r.get(k, float("nan")) for r in rows]
                sm[k] = rolling_mean(y, w)
                if seed_mean:
                    ax.plot(xs, sm[k], color=col[label], ls=sty[label][1], alpha=0.3, lw=0.8)
                else:
                    ax.plot(xs, y, color=col[label], alpha=0.25, lw=0.7)
                    ax.plot(xs, sm[k], color=col[label], ls=sty[label][1], lw=1.8, label=label if i == 0 else None)
            smooth.append((xs, sm))
            drawn = True
        if seed_mean and smooth:
            grid = max((xs for xs, _ in smooth), key=len)
            for ax, k in zip(axes, keys):
                ys = np.stack([np.interp(grid, xs, sm[k], left=np.nan, right=np.nan) if len(xs) > 1 else
                               np.where(grid == xs[0], sm[k][0], np.nan) for xs, sm in smooth])
                with np.errstate(all="ignore"):
                    finite = np.isfinite(ys)
                    mean = np.where(finite.any(0), np.nansum(ys, 0) / np.maximum(finite.sum(0), 1), np.nan)
                ax.plot(grid, mean, color=col[label], ls=sty[label][1], lw=2.0,
                        label=f"{label} (mean of {len(smooth)} seeds)" if len(smooth) > 1 else label)
    for ax, k in zip(axes, keys):
        if k == "D_dB":
            for ref, d in (references or {}).items():
                if d is not None and math.isfinite(d):
                    ax.axhline(d, ls="--", lw=1, color=col[ref], label=f"{ref} (evaluation)")
        ax.set_xlabel("wall time (min)" if x == "wall_time_s" else X_LABELS.get(x, x))
        if x == "env_steps":  # 50k, 100k, ... instead of overlapping six-digit tick labels
            ax.xaxis.set_major_formatter(_thousands)
        ax.set_ylabel(CURVE_LABELS.get(k, k))
        ax.grid(alpha=0.3)
    return drawn


def training_curves_figure(curves: dict, path, title: str, keys: Sequence[str] = ("reward_mean", "D_dB", "M_dB"),
                           x_keys: Sequence[str] = ("env_steps",), window: Optional[int] = None,
                           references: Optional[dict] = None, seed_mean: bool = False) -> bool:
    """The project's training-curve figure: one row per x axis (``x_keys``), one column per quantity, the
    legend below the panels (``seed_mean``: see :func:`draw_training_curves`). Writes ``path`` (PNG) and
    returns True when a curve was drawn (the file is written either way)."""
    plt = offscreen_pyplot()
    fig, axes = plt.subplots(len(x_keys), len(keys), figsize=(5 * len(keys), 3.6 * len(x_keys) + 0.8), dpi=90,
                             squeeze=False)
    drawn = False
    for row, xk in zip(axes, x_keys):
        drawn = draw_training_curves(row, curves, keys, x=xk, window=window, references=references,
                                     seed_mean=seed_mean) or drawn
    fig.suptitle(title, fontsize=10)
    if drawn:
        handles, labels = axes[0, list(keys).index("D_dB") if "D_dB" in keys else 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    fig.savefig(path)
    plt.close(fig)
    return drawn


def beam_image(ax, offsets: np.ndarray, pattern_db: np.ndarray, title: str = ""):
    """The beam window (``physics.pattern.beam_window``) as an image on ``ax``: offsets in mrad, -30 to
    0 dB relative to full coherence, the BS direction marked with a cyan +. Returns the image."""
    off = np.asarray(offsets) * 1e3
    im = ax.imshow(np.asarray(pattern_db).T, origin="lower", extent=[off[0], off[-1], off[0], off[-1]], vmin=-30, vmax=0,
                   cmap="magma")
    ax.plot([0], [0], "c+", ms=10)
    if title:
        ax.set_title(title, fontsize=9)
    ax.set_xlabel(BEAM_OFFSET_LABEL, fontsize=8)
    ax.set_ylabel(BEAM_OFFSET_LABEL, fontsize=8)
    return im


def swarm_frame(start_xy: np.ndarray, now_xy: np.ndarray, weights: np.ndarray, t_s: float, offsets: np.ndarray,
                pattern_db: np.ndarray, d_db: float, m_db: float) -> np.ndarray:
    """An RGB image (H, W, 3) uint8 for ``render()``: the swarm seen from above (start and now, colour =
    weight; positions in m) and the beam window around the BS with D and M (dB) in the title."""
    plt = offscreen_pyplot()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(8, 3.6), dpi=80)
    ax0.scatter(start_xy[:, 0], start_xy[:, 1], s=18, facecolors="none", edgecolors="grey", label="start")
    sc = ax0.scatter(now_xy[:, 0], now_xy[:, 1], c=weights, cmap="viridis", vmin=0, vmax=1, s=22,
                     label="now (colour = weight)")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    ax0.set_title(f"swarm, t = {t_s:.1f} s")
    ax0.legend(fontsize=6, loc="upper right")
    fig.colorbar(sc, ax=ax0, fraction=0.046)
    im = beam_image(ax1, offsets, pattern_db, f"beam at BS: D {d_db:.1f} dB, M {m_db:.1f} dB")
    ax1.set_ylabel("")
    fig.colorbar(im, ax=ax1, fraction=0.046, label="dB rel. coherent")
    fig.tight_layout()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img
