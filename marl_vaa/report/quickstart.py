"""The quickstart's table and figure: evaluation summaries of a few policies and the training curves."""

from __future__ import annotations

from pathlib import Path

from .plots import draw_training_curves, offscreen_pyplot
from .text import format_mean_ci

REFERENCE_POLICIES = ("phase_rule", "oracle", "static")


def summary_table(summaries: dict) -> str:
    """The printed table: D, M, M refined, reward (mean ± 95% CI over episodes) and recovery per policy."""
    lines = [f"{'policy':<11} {'D (dB, higher better)':>22} {'M (dB, lower better)':>21} {'M refined (dB)':>15} "
             f"{'reward':>16} {'recovery':>9}"]
    for name, s in summaries.items():
        lines.append(f"{name:<11} {format_mean_ci(s['D_dB'], s['D_dB_ci95']):>22} "
                     f"{format_mean_ci(s['M_dB'], s['M_dB_ci95']):>21} "
                     f"{format_mean_ci(s.get('M_refined_dB')):>15} {format_mean_ci(s['reward'], s['reward_ci95'], 3):>16} "
                     f"{format_mean_ci(s['recovery_fraction']):>9}")
    lines.append("M > 0 dB means a sidelobe stronger than the beam toward the base station; recovery: 0 = static, "
                 "1 = the oracle's D.")
    return "\n".join(lines)


def quickstart_figure(summaries: dict, curves: dict, path: Path, title: str) -> None:
    """D and M per policy (bars with 95% CI) and the training curves of D (the project's training-curve
    plot, with the evaluated reference policies as dashed lines). ``curves``: {label: [progress rows, ...]}."""
    plt = offscreen_pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), dpi=90)
    names = list(summaries)
    for ax, key, ylabel in ((axes[0], "D_dB", "D toward the BS (dB, higher is better)"),
                            (axes[1], "M_dB", "M, training sampler (dB, lower is better)")):
        ax.bar(names, [summaries[n][key] for n in names], yerr=[summaries[n][key + "_ci95"] for n in names], capsize=3)
        ax.set_ylabel(ylabel)
        ax.tick_params(axis="x", rotation=20)
    axes[1].axhline(0.0, color="grey", lw=0.8, ls=":")
    refs = {r: summaries[r]["D_dB"] for r in REFERENCE_POLICIES if r in summaries}
    draw_training_curves([axes[2]], curves, keys=("D_dB",), references=refs)
    axes[2].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
