"""Train every run of an experiment (marl-vaa compare without the evaluation and the report).

    python -m train.experiment_runs --config configs/experiments/quick.yaml [--presets paper-8] [--out DIR]

Trains (or reuses, or resumes) each learned algorithm once per preset and training seed, exactly as
marl-vaa compare would, into <out>/runs; a later marl-vaa compare with the same --config and --out
reuses them. Workers on disjoint --presets may run at once on the same --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from marl_vaa.experiments import Runner, load_experiment

__all__ = ["build_parser", "main"]

PROG = "python -m train.experiment_runs"


def build_parser() -> argparse.ArgumentParser:
    """The script's options (plain-text help with defaults)."""
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog=PROG, description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, metavar="FILE", help="experiment YAML (required)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: out/<experiment name>)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an experiment key, dotted keys, YAML values, repeatable (default: none)")
    p.add_argument("--presets", default=None, metavar="P1,P2", help="train these presets only (default: every preset)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar over the runs (default: bar on)")
    return p


def main(argv=None) -> Path:
    """Parse the options and train the experiment's runs; returns the output folder."""
    a = build_parser().parse_args(argv)
    try:
        exp = load_experiment(a.config, a.set)
        out = Path(a.out) if a.out else Path("out") / exp.name
        runner = Runner(exp, out, progress=not a.no_progress)
        only = [x.strip() for x in a.presets.split(",") if x.strip()] if a.presets else None
        runner.check_presets(only)
        out.mkdir(parents=True, exist_ok=True)
        runner.train_all(only)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"{PROG}: {e}") from None
    print(f"runs in {out / 'runs'}")
    return out


if __name__ == "__main__":
    main()
