"""marl-vaa compare: train and evaluate every algorithm on a grid of scenarios and seeds, write a report.

Trains each learned algorithm once per swarm size (preset) and training seed, evaluates every policy
(learned and fixed) on every scenario (wind type x mean wind speed) on the same held-out episodes, and
writes report.md with tables and PNG figures into the output folder. Work already done is reused, so
an interrupted comparison resumes where it stopped; a finished run trained with a different config is
an error, never silently reused.

The experiment YAML schema: marl_vaa/experiments/spec.py. Examples: configs/experiments/quick.yaml,
configs/experiments/paper.yaml, configs/experiments/comparison.yaml (both problem settings, hold and
drift, policy variants, the consensus-rounds and noise sweeps). The layout of the output folder:
marl_vaa/experiments/__init__.py.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from .experiments import Experiment, RunSpec, Scenario, load_experiment, plan_text, run_finished, run_meta
from .experiments.ray_runner import make_runner
from .experiments.runner import check_presets
from .artifacts import check_folder
from .experiments.store import resumable_files

__all__ = ["main", "Experiment", "RunSpec", "Scenario", "load_experiment", "plan_text", "run_finished", "run_meta"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``marl-vaa compare`` (plain-text help, every option with its default)."""
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="marl-vaa compare", description=first.split(": ", 1)[1][0].upper() + first.split(": ", 1)[1][1:], epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, metavar="FILE",
                   help="experiment YAML, such as configs/experiments/quick.yaml (required)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder for runs, cells, figures and report.md (default: out/<experiment name>)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an experiment key, dotted keys, YAML values, repeatable; for example "
                        "--set eval.episodes=5 --set seeds=[0] (default: none)")
    p.add_argument("--plan", action="store_true",
                   help="print the training runs and cell counts and do nothing else (default: off)")
    p.add_argument("--presets", default=None, metavar="P1,P2",
                   help="partial run for one worker: train and evaluate these presets only and write no report; "
                        "workers on disjoint presets may run at once on the same --out, then one run without "
                        "--presets writes the report (default: every preset of the experiment)")
    p.add_argument("--reverse", action="store_true",
                   help="walk the training runs and evaluation cells last-first, so that a second local worker on "
                        "the same --presets meets the first in the middle instead of repeating its work; a run "
                        "that another worker is training (its runs/<run>.lock) is skipped and its cells are left "
                        "for the final pass (default: first-first)")
    p.add_argument("--executor", default="local", choices=("local", "ray"),
                   help="local: train and evaluate in this process; ray: every training run and evaluation cell "
                        "as a Ray task (pip install -e '.[ray]' in the checkout; same run folders, cells and report) "
                        "(default: local)")
    p.add_argument("--address", default=None, metavar="ADDRESS",
                   help="with --executor ray: the Ray cluster to join ('auto' or HOST:PORT of `ray start --head`; "
                        "--out must then be on a file system every node shares) (default: start Ray on this "
                        "machine)")
    p.add_argument("--resumable-files", action="store_true",
                   help="print the files of --out that a later sitting or another machine needs to resume this "
                        "experiment (runs' configs, progress and policies, unfinished runs' checkpoints, cells, "
                        "logs), one path per line, and do nothing else; for example pipe them to "
                        "`git add -f --pathspec-from-file=-` or `tar -T -` (default: off)")
    p.add_argument("--extend", action="store_true",
                   help="continue the finished recurrent runs of --out that were trained with a smaller env-step "
                        "budget (and otherwise the same config) from their final checkpoint to the experiment's "
                        "budget, exactly as if trained with it from the start, instead of refusing them; their "
                        "policy files are replaced and their cells evaluated again, so copy --out first to keep "
                        "the shorter runs (default: off)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars for training runs, evaluation cells and the report; log lines only "
                        "(default: bars on)")
    return p


def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    only = [x.strip() for x in a.presets.split(",") if x.strip()] if a.presets else None
    try:
        exp = load_experiment(a.config, a.set)
        check_presets(exp, only)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"marl-vaa compare: {e}")
    if a.plan:
        print(plan_text(exp))
        return
    try:
        out = check_folder(a.out if a.out is not None else Path("out") / exp.name, "--out")
    except ValueError as e:
        raise SystemExit(f"marl-vaa compare: {e}")
    if a.resumable_files:
        print("\n".join(str(f) for f in resumable_files(out)))
        return
    from tqdm.auto import tqdm

    from .report.comparison import write_report

    progress = not a.no_progress
    log = (lambda s: tqdm.write(s)) if progress else (lambda s: print(s, flush=True))
    try:
        runner = make_runner(a.executor, exp, out, address=a.address, log=log, progress=progress, reverse=a.reverse,
                             extend=a.extend)
        times = runner.run(only_presets=only)
    except ValueError as e:
        raise SystemExit(f"marl-vaa compare: {e}")
    cells = runner.cells
    if only is not None:
        log(f"[compare] partial run for {', '.join(only)} done ({cells.evaluated} cells evaluated, {cells.reused} "
            f"reused; {times.wall_seconds:.0f} s); run again without --presets to write the report")
        return
    report = write_report(exp, out, cells, times, shlex.join(["marl-vaa", "compare"] + argv), log=log,
                          progress=progress)
    log(f"[compare] wrote {report} ({cells.evaluated} cells evaluated, {cells.reused} reused; "
        f"{times.wall_seconds:.0f} s)")


if __name__ == "__main__":
    main()
