"""Train every learner on paper-8 and paper-16 with several seeds, evaluate, and write docs/training.md.

    python -m train.training_report [--config configs/experiments/training.yaml] [--out out/training]
                                    [--presets paper-8] [--doc docs/training.md] [--set KEY=VALUE]

The experiment file names the learners, seeds, env-step budgets and the one evaluation scenario
(configs/experiments/training.yaml: moderate Dryden on a 5 m/s mean wind, position hold, 3 seeds).
Finished runs and evaluated cells in --out are reused and an interrupted run resumes, so the page can be
built in several sittings; with --presets the command is one worker's part (no page), and workers on
disjoint presets may share --out at once. The page's written sections (below its marker line) are kept.
The work is done by marl_vaa.experiments.training_study and marl_vaa.report.training.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from marl_vaa.experiments import load_experiment
from marl_vaa.experiments.training_study import EXPERIMENT, run_study, study_results
from marl_vaa.report.training import write_training_doc
from marl_vaa.resources import find_config
from marl_vaa.runio import write_json

__all__ = ["build_parser", "command_line", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The script's options (plain-text help, every option with its default)."""
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="python -m train.training_report", description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=EXPERIMENT, help=f"the study's experiment file (default: {EXPERIMENT})")
    p.add_argument("--out", default="out/training", help="where the runs and cells go (default: out/training)")
    p.add_argument("--presets", default=None, metavar="P1,P2",
                   help="one worker's part: train and evaluate these presets only and write no page "
                        "(default: every preset, then the page)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an experiment key, dotted, YAML value, repeatable, e.g. --set seeds=[0] "
                        "(default: none)")
    p.add_argument("--doc", default="docs/training.md", help="the page to write (default: docs/training.md)")
    p.add_argument("--extend", action="store_true",
                   help="continue finished recurrent runs of --out trained with a smaller env-step budget to the "
                        "experiment's, as marl-vaa compare --extend (default: off)")
    return p


def command_line(a: argparse.Namespace) -> str:
    """The command that reproduces the page (named in its provenance header)."""
    parts = ["python -m train.training_report"]
    if a.config != EXPERIMENT:
        parts.append(f"--config {a.config}")
    parts.append(f"--out {a.out}")
    parts += [f"--set {s}" for s in a.set]
    return " ".join(parts)


def main(argv=None) -> None:
    a = build_parser().parse_args(argv)
    try:
        exp = load_experiment(find_config(a.config, "experiment"), sets=a.set)
        presets = [p for p in a.presets.split(",") if p] if a.presets else None
        out, doc = Path(a.out), Path(a.doc)
        run_study(exp, out, presets, extend=a.extend)
        if presets is not None:
            print(f"presets {', '.join(presets)} done; run without --presets to write {doc}")
            return
        results = study_results(exp, out)
    except (ValueError, FileNotFoundError) as e:
        sys.exit(f"python -m train.training_report: {e}")
    write_json(out / "training_report.json", {"experiment": exp.raw, "results": results})
    write_training_doc(results, command_line(a), exp.episodes, exp.refined_episodes, exp.torch_threads, doc,
                       exp.eval_seed, a.config)


if __name__ == "__main__":
    main()
