"""Held-out learning curves of several seeds of one recipe: each run's kept checkpoints on the same episodes.

    python train/heldout_curves.py out/abl8-drift-shear-obsnorm-prior-diff-until200k-800k/runs/* --episodes 16 \
        --refined-episodes 0 --markdown docs/ablation/NAME/heldout_curve.md

For each run directory (trained with ``checkpoint_keep_every``) this runs ``marl-vaa evaluate RUN --checkpoints``
(:func:`marl_vaa.evaluate.evaluate_curve`: every kept checkpoint and the final policy on the held-out episodes of the
run's own scenario, seed 1000003, written to ``RUN/eval-checkpoints``; points already there are read back), then
writes one table: per env-step count, the mean ± 95% CI over the runs of the per-run held-out means of D (dB), M (dB),
the reward and the recovery fraction, with each run's D. The runs should be seeds of one config: their checkpoints
are matched by env steps. With ``--markdown FILE`` each run's points are also written to FILE with the suffix .json
(``{"runs": {run name: [point, ...]}}``), which ``train/ablation_summary.py --pair FOLDER/FILE.json@ENV_STEPS`` pairs
by seed with any other ablation.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.artifacts import atomic_write_text  # noqa: E402
from marl_vaa.config import EnvConfig  # noqa: E402
from marl_vaa.evaluate import EVAL_SEED, curve_points, evaluate_curve, mean_ci, resolve_policy  # noqa: E402


def run_curve(run: Path, episodes: int, refined_episodes, progress: bool) -> list[dict]:
    """The held-out curve of one run on its own training scenario (RUN/eval-checkpoints)."""
    scenario = EnvConfig.from_dict(resolve_policy(str(curve_points(run)[-1])).meta["env"])
    return evaluate_curve(run, scenario, run / "eval-checkpoints", episodes=episodes, seed=EVAL_SEED,
                          refined_episodes=refined_episodes, progress=progress, log=lambda m: print(f"[{run.name}] {m}"))


def curve_table(curves: dict[str, list[dict]]) -> str:
    """Markdown: one row per env-step count present in every run's curve."""
    steps = sorted(set.intersection(*[{r["env_steps"] for r in c} for c in curves.values()]))
    by = {name: {r["env_steps"]: r for r in c} for name, c in curves.items()}
    lines = ["| env steps | D (dB) | D per run (dB) | M (dB) | reward | recovery |", "|---|---|---|---|---|---|"]
    for s in steps:
        rows = [by[n][s] for n in curves]

        def cell(key, digits=2):
            m, ci = mean_ci([r[key] for r in rows])
            return f"{m:.{digits}f}" + (f" ± {ci:.{digits}f}" if ci == ci else "")

        per = " / ".join(f"{r['D_dB']:.2f}" for r in rows)
        lines.append(f"| {s:,} | {cell('D_dB')} | {per} | {cell('M_dB')} | {cell('reward')} | "
                     f"{cell('recovery_fraction', 3)} |")
    return "\n".join(lines)


#: what the curve's JSON keeps of each point
POINT_KEYS = ("env_steps", "D_dB", "M_dB", "reward", "recovery_fraction")


def curve_json(curves: dict[str, list[dict]]) -> str:
    """``{"runs": {run name: [{env_steps, D_dB (dB), M_dB (dB), reward, recovery_fraction}, ...]}}`` as text."""
    return json.dumps({"runs": {n: [{k: r[k] for k in POINT_KEYS} for r in c] for n, c in curves.items()}},
                      indent=1) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run directories trained with checkpoint_keep_every")
    p.add_argument("--episodes", type=int, default=16, help="held-out episodes per point (default: 16)")
    p.add_argument("--refined-episodes", type=int, default=None,
                   help="episodes of the refined M search per point (default: all; 0: none)")
    p.add_argument("--markdown", type=Path, default=None,
                   help="also write the table here, and each run's points beside it as .json (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: progress bars)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    try:
        curves = {run.name: run_curve(run, a.episodes, a.refined_episodes, not a.no_progress) for run in a.runs}
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"heldout_curves: {e}") from None
    table = curve_table(curves)
    head = (f"Held-out learning curve, {len(curves)} run(s) ({', '.join(curves)}), {a.episodes} episodes (seed "
            f"{EVAL_SEED}) of each run's own scenario per point; mean ± 95% CI (Student t) over the runs.\n\n"
            f"Command: `python train/heldout_curves.py {' '.join(str(r) for r in a.runs)} --episodes {a.episodes}"
            + (f" --refined-episodes {a.refined_episodes}" if a.refined_episodes is not None else "") + "`\n\n")
    print(table)
    if a.markdown is not None:
        a.markdown.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(a.markdown, head + table + "\n")
        atomic_write_text(a.markdown.with_suffix(".json"), curve_json(curves))
        print(f"wrote {a.markdown} and {a.markdown.with_suffix('.json')}")


if __name__ == "__main__":
    main()
