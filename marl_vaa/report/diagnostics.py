"""Learning-curve diagnostics of training runs: D, recovery, entropy, KL, explained variance, action std.

    python -m marl_vaa.report.diagnostics RUN_DIR [RUN_DIR ...] [--label NAME ...] \\
        [--marks 8] [--markdown OUT.md] [--png OUT.png]

Reads each run's progress.csv (one row per update, written by the recurrent trainer) and gives, at
evenly spaced env-step marks, the mean of each quantity over the updates since the previous mark,
plus a figure of the curves (raw faint, rolling mean bold). These are the quantities that say why a
learner stalls: an entropy and action std that stay at their initial values (the policy has not
committed), a KL pinned at the adaptive step size's target (each update is as large as allowed and
still buys little), an explained variance near 0 (the critic cannot tell good states from bad, so
the advantages are mostly noise).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..artifacts import atomic_write_text, read_progress

KEYS = ("D_dB", "recovery_fraction", "entropy", "approx_kl", "explained_variance", "action_std")


def at_marks(rows: list[dict], marks: int, keys: Sequence[str] = KEYS) -> list[dict]:
    """Mean of each key over the rows in each of ``marks`` equal env-step intervals of a run."""
    if not rows:
        return []
    end = rows[-1]["env_steps"]
    edges = [end * (i + 1) / marks for i in range(marks)]
    out, lo = [], 0.0
    for hi in edges:
        sel = [r for r in rows if lo < r["env_steps"] <= hi]
        lo = hi
        if not sel:
            continue
        row = {"env_steps": int(sel[-1]["env_steps"])}
        for k in keys:
            vals = [r.get(k, float("nan")) for r in sel]
            vals = [v for v in vals if math.isfinite(v)]
            row[k] = float(np.mean(vals)) if vals else float("nan")
        out.append(row)
    return out


def markdown(runs: dict[str, list[dict]], marks: int, keys: Sequence[str] = KEYS) -> str:
    """One table per run: env steps and the mean of every key per mark."""
    parts = []
    for label, rows in runs.items():
        parts += [f"**{label}** ({int(rows[-1]['env_steps']):,} env steps, {len(rows)} updates)" if rows
                  else f"**{label}**: no progress rows", ""]
        if not rows:
            continue
        parts += ["| env steps | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
        for r in at_marks(rows, marks, keys):
            parts.append(f"| {r['env_steps']:,} | " + " | ".join(f"{r[k]:.3f}" for k in keys) + " |")
        parts.append("")
    return "\n".join(parts)


def figure(runs: dict[str, list[dict]], path: str | Path, title: str, keys: Sequence[str] = KEYS) -> bool:
    """The curves of every key, one panel each in rows of three (raw faint, rolling mean bold), legend below."""
    from .plots import draw_training_curves, offscreen_pyplot

    plt = offscreen_pyplot()
    cols = min(3, len(keys))
    nrows = -(-len(keys) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.6 * cols, 3.3 * nrows + 0.6), dpi=90, squeeze=False)
    flat = list(axes.ravel())
    drawn = draw_training_curves(flat[: len(keys)], {k: [v] for k, v in runs.items()}, keys)
    for ax in flat[len(keys):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    handles, labels = flat[0].get_legend_handles_labels()
    if labels:
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    fig.savefig(path)
    plt.close(fig)
    return drawn


def main(argv: Optional[list[str]] = None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.report.diagnostics", description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", help="run directories holding progress.csv")
    p.add_argument("--label", action="append", default=None, help="name of each run, in order (default: the folder name)")
    p.add_argument("--marks", type=int, default=8, help="env-step marks per table (default: %(default)s)")
    p.add_argument("--markdown", default=None, help="write the tables to this file (default: print them)")
    p.add_argument("--png", default=None, help="write the figure to this file (default: none)")
    a = p.parse_args(argv)
    if a.marks < 1:
        p.error(f"--marks must be >= 1, got {a.marks}")
    labels = a.label or [Path(r).name for r in a.runs]
    if len(labels) != len(a.runs):
        p.error(f"{len(labels)} --label value(s) for {len(a.runs)} run(s): give one per run or none")
    missing = [r for r in a.runs if not (Path(r) / "progress.csv").is_file()]
    if missing:
        p.error(f"no progress.csv in {', '.join(missing)}")
    runs = {lab: read_progress(r) for lab, r in zip(labels, a.runs)}
    md = markdown(runs, a.marks)
    if a.markdown:
        atomic_write_text(a.markdown, md)
    else:
        print(md)
    if a.png:
        figure(runs, a.png, "learning-curve diagnostics: " + ", ".join(labels))


if __name__ == "__main__":
    main()
