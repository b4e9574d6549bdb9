"""What the training entry scripts share: the options of one run and training it with marl_vaa.train."""

from __future__ import annotations

import argparse
from pathlib import Path

from marl_vaa.config import preset_names
from marl_vaa.train import load_train_config, read_config_dir, train

__all__ = ["build_parser", "run"]


def build_parser(prog: str, doc: str, algos: tuple) -> argparse.ArgumentParser:
    """Options of a one-run training script for the algorithms ``algos`` (plain-text help with defaults)."""
    first, rest = doc.split("\n\n", 1)
    p = argparse.ArgumentParser(prog=prog, description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", required=True, choices=algos, help=f"the algorithm, one of {', '.join(algos)} (required)")
    p.add_argument("--preset", default="paper-8", choices=preset_names(),
                   help="the swarm preset; the config is configs/<algo>-<preset>.yaml (default: paper-8)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="a training YAML instead of configs/<algo>-<preset>.yaml (default: none)")
    p.add_argument("--seed", type=int, default=None, help="training seed (default: the config's)")
    p.add_argument("--run-dir", default=None, metavar="DIR", help="where the run goes (default: the config's run_dir)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, dotted keys, YAML values, repeatable (default: none)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: bar on)")
    return p


def run(a: argparse.Namespace, prog: str) -> Path:
    """Load the run's config from the parsed options, train it and return the policy file."""
    path = Path(a.config) if a.config else read_config_dir() / f"{a.algo}-{a.preset}.yaml"
    sets = list(a.set) + ([f"seed={a.seed}"] if a.seed is not None else []) + \
        ([f"run_dir={a.run_dir}"] if a.run_dir else [])
    try:
        tc = load_train_config(path, sets)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"{prog}: {e}") from None
    if tc.algo != a.algo:
        raise SystemExit(f"{prog}: {path} trains {tc.algo}, not --algo {a.algo}")
    policy = train(tc, progress=not a.no_progress)
    print(f"policy written to {policy}")
    return policy
