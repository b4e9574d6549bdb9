"""The generalisation sweeps' figures: D against consensus rounds (the decentralisation trade-off) and
D against each estimation-noise or delay value. Each takes plain tables ({key: {metric: estimate}})
and writes one PNG."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Optional

from .figures import label
from .plots import colours, offscreen_pyplot


def _finite(x: float) -> bool:
    return x is not None and math.isfinite(x)


def consensus_figure(rows: dict, refs: dict, rounds: list, ranges: list, policies: list, preset: str,
                     scenario: str, path: Path) -> bool:
    """D (dB) against consensus rounds, one line per policy (colour) and communication range (line style),
    the reference policies (centralised learners, oracle) as horizontal dashed lines.

    ``rows[(policy, comm_range, rounds)]`` and ``refs[policy]`` are {metric: MetricEstimate}; ``rounds``
    holds integers and ``exact`` (the exact mean, drawn at the right end). Error bars: 95% CI. Writes
    ``path``; returns True when a point was drawn."""
    plt = offscreen_pyplot()
    col = colours(list(policies) + list(refs))
    styles = ["-", "--", ":", "-."]
    xs = list(range(len(rounds)))
    fig, ax = plt.subplots(figsize=(8.5, 5), dpi=90)
    drawn = False
    for p in policies:
        for j, r in enumerate(ranges):
            est = [rows.get((p, r, k)) for k in rounds]
            m = [e["D_dB"].mean if e else float("nan") for e in est]
            ci = [e["D_dB"].ci if e and _finite(e["D_dB"].ci) else 0.0 for e in est]
            if not any(_finite(v) for v in m):
                continue
            ax.errorbar(xs, m, yerr=ci, color=col[p], ls=styles[j % len(styles)], marker="o", ms=4, capsize=2,
                        label=f"{label(p)}, range {r:g} m")
            drawn = True
    for p, e in refs.items():
        if _finite(e["D_dB"].mean):
            ax.axhline(e["D_dB"].mean, color=col[p], ls="--", lw=1.2, alpha=0.8, label=f"{label(p)} (reference)")
            drawn = True
    ax.set_xticks(xs)
    ax.set_xticklabels([str(k) for k in rounds])
    ax.set_xlabel("consensus rounds per decision (exact: the exact swarm mean)")
    ax.set_ylabel("D toward the BS (dB, higher is better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
    ax.set_title(textwrap.fill(f"The decentralisation trade-off, {preset}, {scenario}: D against the rounds of "
                               "average consensus on the shared phasor (error bars: 95% CI)", width=90), fontsize=9)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return drawn


def noise_figure(rows: dict, sweeps: dict, policies: list, preset: str, scenario: str, path: Path,
                 units: dict, own: Optional[dict] = None) -> bool:
    """D (dB) against each swept value, one panel per swept key, one line per policy.

    ``rows[(policy, key, value)]`` is {metric: MetricEstimate}; ``sweeps`` {key: [values]}; ``units``
    {key: unit}; ``own``: {key: the scenario's own value}, marked by a dotted vertical line. Writes ``path``;
    returns True when a point was drawn."""
    plt = offscreen_pyplot()
    col = colours(policies)
    keys = list(sweeps)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys) + 1.5, 4.2), dpi=90, squeeze=False, sharey=True)
    drawn = False
    for ax, k in zip(axes[0], keys):
        vals = list(sweeps[k])
        for p in policies:
            est = [rows.get((p, k, v)) for v in vals]
            m = [e["D_dB"].mean if e else float("nan") for e in est]
            ci = [e["D_dB"].ci if e and _finite(e["D_dB"].ci) else 0.0 for e in est]
            if any(_finite(v) for v in m):
                ax.errorbar(vals, m, yerr=ci, color=col[p], marker="o", ms=4, capsize=2, label=label(p))
                drawn = True
        if own and k in own:
            ax.axvline(own[k], color="grey", ls=":", lw=1.0, label="the preset's own value")
        ax.set_xlabel(f"{k} ({units.get(k, '')})")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("D toward the BS (dB, higher is better)")
    handles, labels_ = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels_, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8, frameon=False)
    fig.suptitle(f"D against estimation noise and observation delay, {preset}, {scenario} (one key swept at a "
                 "time; error bars: 95% CI)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return drawn
