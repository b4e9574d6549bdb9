"""The comparison's figures: D against M, D and M against wind speed (the headline figure), the beam
before / degraded / recovered, and the swarm's displacement. Each takes plain tables or traces and
writes one PNG."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Optional

import numpy as np

from ..algos.policies import POLICY_NAMES
from .plots import BEAM_OFFSET_LABEL, beam_image, offscreen_pyplot, series_styles

# display names of the algorithms and fixed policies
LABELS = {"mappo": "MAPPO", "ppo_la": "PPO-LA", "ppo": "PPO", "ddpg": "DDPG", "sac": "SAC", "dqn": "DQN",
          "static": "static", "phase_rule": "phase_rule", "oracle": "oracle", "gradient_oracle": "gradient_oracle"}
#: the non-learning policies a deployment could use: the decentralised ones (the oracle and the clairvoyant
#: references know too much)
HAND_MADE = tuple(n for n, cls in POLICY_NAMES.items() if cls.decentralised)
#: the references of the headline figure: the per-step optimum and the realistic setting's ceiling
REFERENCES = ("oracle", "clairvoyant")
#: the references' colours in every comparison figure (dashed lines)
REFERENCE_COLOURS = {"oracle": "black", "clairvoyant": "dimgrey"}


def policy_styles(policies: list, groups: Optional[list] = None) -> dict:
    """{policy: (colour, line style, hollow)} of a comparison figure: each of ``groups`` (such as the learned
    and the fixed policies) its own colour cycle and style, the references black and grey, dashed."""
    return series_styles(policies, groups, {r: c for r, c in REFERENCE_COLOURS.items() if r in policies})


def label(name: str) -> str:
    """The display name of a policy."""
    return LABELS.get(name, name)


def headline_names(policies: list) -> dict:
    """Legend names of the headline series: the policy and its role."""
    def role(p):
        return ("upper bound" if p == "oracle" else "ceiling, not causal" if p == "clairvoyant" else
                "best hand-made" if p in HAND_MADE else "best learned")

    return {p: f"{label(p)} ({role(p)})" for p in policies}


def headline_policies(overall: dict, learned: list, fixed: list) -> list:
    """The few series of the headline figure: the best learned policy, the best hand-made one (by overall D)
    and the references (oracle, clairvoyant) among ``fixed``, those that exist in ``overall``."""
    def best(names):
        ok = [n for n in names if n in overall and math.isfinite(overall[n]["D_dB"].mean)]
        return max(ok, key=lambda n: overall[n]["D_dB"].mean) if ok else None

    out = [best(learned), best([f for f in fixed if f in HAND_MADE])] + [r for r in REFERENCES if r in fixed and r in overall]
    return [p for p in out if p is not None]


def d_vs_m(rows: dict, policies: list, winds: list, preset: str, path: Path, groups: Optional[list] = None) -> None:
    """D against M per policy (colour) and wind type (marker); ``rows[(policy, wind)] = {metric: estimate}``;
    ``groups``: see :func:`policy_styles` (the second group's markers hollow)."""
    plt = offscreen_pyplot()
    sty = policy_styles(policies, groups)
    col = {p: v[0] for p, v in sty.items()}
    markers = "osD^v<>ph*"
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.4), dpi=90, sharey=True)
    for ax, mk in zip(axes, ("M_dB", "M_refined_dB")):
        for p in policies:
            for j, w in enumerate(winds):
                a = rows.get((p, w))
                if not a or not math.isfinite(a["D_dB"].mean) or not math.isfinite(a[mk].mean):
                    continue
                ax.scatter(a[mk].mean, a["D_dB"].mean, marker=markers[j % len(markers)], s=45,
                           **({"facecolors": "none", "edgecolors": col[p], "linewidths": 1.4} if sty[p][2] else {"color": col[p]}))
        ax.set_xlabel({"M_dB": "M, training sampler (dB, lower is better)",
                       "M_refined_dB": "M, refined sampler (dB, lower is better)"}[mk])
        ax.axvline(0.0, color="grey", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("D toward the BS (dB, higher is better)")
    from matplotlib.lines import Line2D

    h = [Line2D([], [], color=col[p], marker="o", ls="", label=label(p), markerfacecolor="none" if sty[p][2] else col[p])
         for p in policies]
    h += [Line2D([], [], color="grey", marker=markers[j % len(markers)], ls="", label=w) for j, w in enumerate(winds)]
    fig.legend(handles=h, fontsize=8, loc="center left", bbox_to_anchor=(0.86, 0.5), frameon=False)
    fig.suptitle(textwrap.fill(f"D against M per policy (colour) and wind type (marker), {preset}; mean over speeds and "
                               "seeds; upper left is better; right of the dotted line (M > 0 dB) a sidelobe is stronger "
                               "than the beam toward the BS", width=130), fontsize=9)
    fig.tight_layout(rect=(0, 0, 0.85, 0.95))
    fig.savefig(path)
    plt.close(fig)


def d_m_vs_speed(rows: dict, policies: list, winds: list, speeds: list, preset: str, path: Path,
                 title: str = "", names: Optional[dict] = None, groups: Optional[list] = None) -> None:
    """Write :func:`speed_figure` to ``path`` (PNG)."""
    plt = offscreen_pyplot()
    fig = speed_figure(rows, policies, winds, speeds, preset, title, names, groups)
    fig.savefig(path, bbox_inches="tight")  # the legend sits outside the panels
    plt.close(fig)


def speed_figure(rows: dict, policies: list, winds: list, speeds: list, preset: str, title: str = "",
                 names: Optional[dict] = None, groups: Optional[list] = None):
    """D (top row) and M (bottom row) against mean wind speed, one column per wind type, shared y scales per
    row, the legend outside the panels; ``rows[(policy, wind, speed)] = {metric: estimate}``; ``names``:
    legend names by policy (default: the display names); ``groups``: see :func:`policy_styles`. The series
    are spread a little along the speed axis (at most 4% of its span in all) so that their error bars do
    not hide each other. Returns the figure."""
    names = names or {}
    plt = offscreen_pyplot()
    sty = policy_styles(policies, groups)
    span = (max(speeds) - min(speeds)) if len(speeds) > 1 else 1.0
    step = 0.04 * span / max(1, len(policies) - 1)
    dodge = {p: (i - (len(policies) - 1) / 2) * step for i, p in enumerate(policies)}
    fig, axes = plt.subplots(2, len(winds), figsize=(3.4 * len(winds) + 1.6, 6.8), dpi=90, squeeze=False,
                             sharey="row", sharex=True)
    for j, w in enumerate(winds):
        for i, mk in enumerate(("D_dB", "M_dB")):
            ax = axes[i, j]
            for p in policies:
                m = [rows[(p, w, v)][mk].mean if (p, w, v) in rows else float("nan") for v in speeds]
                e = [rows[(p, w, v)][mk].ci if (p, w, v) in rows else float("nan") for v in speeds]
                e = [x if math.isfinite(x) else 0.0 for x in e]
                ax.errorbar([v + dodge[p] for v in speeds], m, yerr=e, color=sty[p][0], ls=sty[p][1], marker="o", ms=3,
                            capsize=2, lw=1.4,
                            mfc="none" if sty[p][2] else sty[p][0], label=names.get(p, label(p)))
            ax.set_xticks(list(speeds))  # the evaluated speeds (the series sit a little beside them)
            if i == 0:
                ax.set_title(w)
            else:
                ax.axhline(0.0, color="grey", lw=0.8, ls=":")
                ax.set_xlabel("mean wind speed (m/s)")
            ax.grid(alpha=0.3)
        axes[0, 0].set_ylabel("D toward the BS (dB)\nhigher is better")
        axes[1, 0].set_ylabel("M, training sampler (dB)\nlower is better; > 0: sidelobe above beam")
    handles, labels_ = axes[0, 0].get_legend_handles_labels()
    width = 3.4 * len(winds) + 1.6
    fig.suptitle(textwrap.fill(title or f"D and M against wind speed, {preset} (error bars: 95% CI, over seeds where "
                                        "there are several)", width=int(width * 11)), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.legend(handles, labels_, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8, frameon=False)
    return fig


def beam(traces: dict, cfg, preset: str, path: Path) -> None:
    """The beam around the BS in one episode: before the wind, degraded (static weights) and recovered by
    each traced policy; ``traces[label] = experiments.traces.episode_trace(...)`` of the same episode."""
    plt = offscreen_pyplot()
    first = next(iter(traces.values()))
    panels = [("before the wind (t = 0, calibrated weights)", first["before"], first["before_D"]),
              (f"degraded: static weights, t = {first['beam_t']:.1f} s", first["degraded"], first["degraded_D"])]
    for name, tr in traces.items():
        if name != "static":
            panels.append((f"recovered by {name}, t = {tr['beam_t']:.1f} s", tr["after"], tr["after_D"]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels), 4.2), dpi=90, squeeze=False)
    im = None
    for ax, (title, pat, d) in zip(axes[0], panels):
        im = beam_image(ax, first["offsets"], pat, f"{title}\nD = {d:.2f} dB")
    for ax in axes[0, 1:]:
        ax.set_ylabel("")
    axes[0, 0].set_ylabel(BEAM_OFFSET_LABEL, fontsize=8)
    fig.colorbar(im, ax=axes[0].tolist(), fraction=0.02, label="power (dB rel. coherent sum of the weights)")
    fig.suptitle(f"Beam around the base station (cyan +), {preset}, {cfg.wind} wind at {cfg.wind_speed:g} m/s, "
                 f"one evaluation episode", fontsize=10)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def displacement(trace: dict, cfg, preset: str, path: Path) -> None:
    """Each UAV's displacement (m), the centroid's, and the relative displacement along the BS direction
    (wavelengths) over one episode (``experiments.traces.episode_trace``)."""
    plt = offscreen_pyplot()
    pos = trace["positions"]  # [T, N, 3]
    t = np.arange(pos.shape[0]) * cfg.dt
    disp = pos - pos[0:1]
    u0 = np.stack(trace["u0"])[: pos.shape[0]]  # u0[t] and positions[t]: both at step t
    along = np.einsum("tnc,tc->tn", disp - disp.mean(1, keepdims=True), u0)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), dpi=90)
    for i in range(pos.shape[1]):
        axes[0].plot(t, np.linalg.norm(disp[:, i], axis=-1), lw=0.9)
        axes[2].plot(t, along[:, i] / cfg.wavelength, lw=0.9)
    for c, name in enumerate("xyz"):
        axes[1].plot(t, disp.mean(1)[:, c], label=f"centroid d{name}")
    axes[0].set_ylabel("|r_i(t) - r_i(0)| (m)")
    axes[0].set_title("each UAV's displacement from its start")
    axes[1].set_ylabel("m")
    axes[1].set_title("common displacement (centroid)")
    axes[1].legend(fontsize=8)
    axes[2].set_ylabel("wavelengths")
    axes[2].set_title("relative displacement along the BS direction\n(what sets the phase error: 1 = 2 pi)")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Swarm displacement over one episode, {preset}, {cfg.wind} wind at {cfg.wind_speed:g} m/s, "
                 f"motion {cfg.motion}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
