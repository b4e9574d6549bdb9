"""Train every algorithm on paper-8 and paper-16, evaluate on 20 held-out episodes, write docs/training.md.

    python -m train.training_report [--minutes 15] [--baseline-minutes 15] [--presets paper-8,paper-16]
                                    [--algos mappo,ppo_la,ppo,ddpg,sac,dqn] [--reuse]

Scenario: the configs/<algo>-<preset>.yaml files (moderate Dryden turbulence, position hold). Each
learned algorithm is trained once (seed 0) under a wall-time cap; the non-learning policies static,
phase_rule and oracle are evaluated on the same held-out episodes. Also measures the time for MAPPO
(batched core) and for SB3 PPO with parameter sharing through SuperSuit to reach phase-rule-level D.
Finished runs are reused with --reuse, so the page can be built in several sittings. The work is done
by marl_vaa.experiments.training_study and marl_vaa.report.training; the algorithm comparison over
seeds and winds is marl-vaa compare (docs/results.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from marl_vaa.experiments.training_study import study_preset
from marl_vaa.report.training import training_curves, write_training_doc
from marl_vaa.runio import write_json
from marl_vaa.train import ALGOS

__all__ = ["build_parser", "command_line", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The script's options (plain-text help, every option with its default)."""
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="python -m train.training_report", description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=15.0,
                   help="wall-time cap of each recurrent run, MAPPO and PPO-LA, in minutes (default: 15)")
    p.add_argument("--baseline-minutes", type=float, default=15.0,
                   help="wall-time cap of each SB3 baseline run, in minutes (default: 15)")
    p.add_argument("--presets", default="paper-8,paper-16", help="comma-separated presets (default: paper-8,paper-16)")
    p.add_argument("--algos", default=",".join(ALGOS), help=f"comma-separated algorithms (default: {','.join(ALGOS)})")
    p.add_argument("--episodes", type=int, default=20, help="held-out evaluation episodes per policy (default: 20)")
    p.add_argument("--refined-episodes", type=int, default=5,
                   help="episodes with the refined and held-out M at the last step (default: 5)")
    p.add_argument("--supersuit-minutes", type=float, default=None,
                   help="wall time of the SB3 + SuperSuit run, in minutes (default: --minutes)")
    p.add_argument("--supersuit-presets", default="paper-8",
                   help="presets for the MAPPO vs SuperSuit timing (default: paper-8)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch threads for training and evaluation (default: 1; 2 were several times slower on a busy 2-core machine)")
    p.add_argument("--out", default="runs/training_report", help="where the runs go (default: runs/training_report)")
    p.add_argument("--doc", default="docs/training.md", help="the page to write (default: docs/training.md)")
    p.add_argument("--reuse", action="store_true", help="reuse finished runs in --out (default: off)")
    p.add_argument("--from-json", action="store_true",
                   help="only rewrite the page from <out>/training_report.json (default: off)")
    return p


def command_line(a: argparse.Namespace) -> str:
    """The command that reproduces the page (named in its provenance header)."""
    return (f"python -m train.training_report --minutes {a.minutes:g} --baseline-minutes {a.baseline_minutes:g} "
            f"--presets {a.presets} --algos {a.algos} --episodes {a.episodes} --refined-episodes {a.refined_episodes}"
            + (f" --supersuit-minutes {a.supersuit_minutes:g}" if a.supersuit_minutes is not None else "")
            + f" --supersuit-presets {a.supersuit_presets}")


def main(argv=None) -> None:
    a = build_parser().parse_args(argv)
    out, doc = Path(a.out), Path(a.doc)
    if a.from_json:
        saved = json.loads((out / "training_report.json").read_text())
        s = argparse.Namespace(**{**vars(build_parser().parse_args([])), **saved["args"]})
        write_training_doc(saved["results"], command_line(s), s.episodes, s.refined_episodes, s.torch_threads, doc,
                           s.minutes, s.baseline_minutes)
        return
    torch.set_num_threads(a.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    algos = [x for x in a.algos.split(",") if x]
    results = {}
    for preset in a.presets.split(","):
        ss = (a.supersuit_minutes if a.supersuit_minutes is not None else a.minutes) \
            if preset in a.supersuit_presets.split(",") else None
        res = study_preset(preset, algos, a.minutes, a.baseline_minutes, out, a.reuse, a.episodes, a.refined_episodes,
                           supersuit_minutes=ss)
        training_curves(res["curves"], preset, doc.parent / f"training_curves_{preset}.png")
        results[preset] = res
        write_json(out / "training_report.json", {"args": {k: v for k, v in vars(a).items() if k != "from_json"},
                                                  "results": results})
    write_training_doc(results, command_line(a), a.episodes, a.refined_episodes, a.torch_threads, doc, a.minutes,
                       a.baseline_minutes)


if __name__ == "__main__":
    main()
