"""What each part of the learner is worth: finished ablations (docs/ablation/<folder>/results*.json) set beside
one reference variant, per preset, as one markdown table of held-out D with the paired difference by seed.

    python train/ablation_summary.py [--root docs/ablation]
    python train/ablation_summary.py --pair paper-8-shared-480k:ppo_la-shared paper-8-shared-480k-anneal:ppo_la-shared-anneal

Each row names, per preset, an ablation results file and the variant in it (the defaults, ROWS, are the
recipe ablations of docs/training.md: 400k env steps, seeds 0-2, the same 16 held-out episodes per preset).
A row's difference is paired by training seed against the reference row of the same preset (same seeds,
same episodes): mean and 95% CI (Student t) of the per-seed differences in dB; "-" where a preset has no run.
``--pair A B`` compares any two finished ablations instead: B minus A, paired by seed, for D, M, reward and
recovery (A and B as ``FOLDER[/FILE]:VARIANT`` under ``--root``, FILE results.json unless given; or as
``FOLDER/heldout_curve.json@ENV_STEPS``, the held-out points at those env steps of a recipe's kept checkpoints,
written by ``train/heldout_curves.py --markdown``, each run's seed read from its name's ``-s<seed>`` ending).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.evaluate import mean_ci  # noqa: E402
from marl_vaa.report.text import format_mean_ci  # noqa: E402

PRESETS = ("realistic-8", "realistic-16")
_RECIPE = "400k-anneal-hidden64-lr1e-3-margin0.1"
#: (label, what it tests, {preset: (folder, results file, variant)}); the first row is the reference
ROWS = [
    ("recipe (mappo-anneal)", "shared LSTM actor, centralised LSTM critic, `shared: centroid`",
     {p: (f"{p}-{_RECIPE}", "results-mappo-anneal.json", "mappo-anneal") for p in PRESETS}),
    ("MLP", "memory: a tanh layer of the same width instead of the LSTMs",
     {p: (f"{p}-400k-mlp-anneal-hidden64-lr1e-3-margin0.1", "results.json", "mappo-anneal") for p in PRESETS}),
    ("wind zeroed", "wind information: the actor's wind estimate set to 0",
     {p: (f"{p}-400k-no-wind-anneal-hidden64-lr1e-3-margin0.1", "results.json", "mappo-anneal") for p in PRESETS}),
    ("wind noisy", "wind information: 5 m/s and 1.5 rad of noise on the estimate (training and evaluation)",
     {p: (f"{p}-400k-noisy-wind-anneal-hidden64-lr1e-3-margin0.1", "results.json", "mappo-noisy-wind")
      for p in PRESETS}),
    ("IPPO", "credit: a local critic over the UAV's own row",
     {"realistic-8": ("realistic-8-400k-ippo-difference-anneal-hidden64-lr1e-3-margin0.1", "results.json", "ippo"),
      "realistic-16": ("realistic-16-400k-ippo-anneal-hidden64-lr1e-3-margin0.1", "results.json", "ippo")}),
    ("IPPO, difference reward", "credit: a local critic and each UAV's own difference reward",
     {p: (f"{p}-400k-ippo-difference-anneal-hidden64-lr1e-3-margin0.1", "results.json", "ippo-difference")
      for p in PRESETS}),
    ("phasor", "sharing: the swarm's mean phasor as well (`shared: phasor`)",
     {p: (f"{p}-{_RECIPE}", "results-mappo-phasor-anneal.json", "mappo-phasor-anneal") for p in PRESETS}),
    ("filter's output (told the model)", "filtering: kalman_rule's expected phasor over the hold as two inputs",
     {p: (f"{p}-400k-filter-anneal-hidden64-lr1e-3-margin0.1", "results.json", "mappo-filter") for p in PRESETS}),
]
REFERENCES = ("phase_rule", "kalman_rule", "consensus_rule", "kalman_consensus_rule")


def seed_values(path: Path, variant: str, key: str = "D_dB") -> dict[str, float]:
    """{seed: held-out ``key``} of ``variant`` in an ablation results file."""
    return {s: float(r[key]) for s, r in json.loads(path.read_text())["variants"][variant]["seeds"].items()}


def reference_value(path: Path, name: str, key: str = "D_dB") -> float:
    """A fixed policy's held-out ``key`` in an ablation results file."""
    return float(json.loads(path.read_text())["references"][name][key])


def summary(root: Path, rows=ROWS, presets=PRESETS) -> str:
    """The markdown table (and the reference policies' line) of ``rows`` over ``presets``."""
    base = {}
    head = "| variant | what it tests | " + " | ".join(f"{p}: D (dB) | {p}: paired difference (dB)" for p in presets) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(presets))]
    for i, (label, what, files) in enumerate(rows):
        cells = [label, what]
        for p in presets:
            if p not in files or not (root / files[p][0] / files[p][1]).is_file():
                cells += ["-", "-"]
                continue
            folder, fname, variant = files[p]
            vals = seed_values(root / folder / fname, variant)
            m, ci = mean_ci(list(vals.values()))
            per = " / ".join(f"{vals[s]:.2f}" for s in sorted(vals))
            cells.append(f"{format_mean_ci(m, ci)} ({per})")
            if i == 0:
                base[p] = (vals, root / folder / fname)
                cells.append("reference")
            else:
                ref = base[p][0]
                common = sorted(set(vals) & set(ref))
                d = [vals[s] - ref[s] for s in common]
                dm, dci = mean_ci(d)
                cells.append(f"{format_mean_ci(dm, dci)} ({' / '.join(f'{x:+.2f}' for x in d)})")
        lines.append("| " + " | ".join(cells) + " |")
    refs = [f"{p}: " + ", ".join(f"{n} {reference_value(base[p][1], n):.2f}" for n in REFERENCES)
            for p in presets if p in base]
    return "\n".join(lines) + "\n\nHand-made policies on the same episodes (D, dB): " + "; ".join(refs) + "."


PAIR_KEYS = ("D_dB", "M_dB", "reward", "recovery_fraction")


def _pair_file(root: Path, spec: str) -> tuple[Path, str]:
    """``FOLDER[/FILE]:VARIANT`` -> (results file, variant); ValueError naming what is wrong."""
    where, sep, variant = spec.rpartition(":")
    if not sep or not where or not variant:
        raise ValueError(f"--pair {spec!r}: expected FOLDER[/FILE]:VARIANT, e.g. paper-8-shared-480k:ppo_la-shared, "
                         f"or FOLDER/heldout_curve.json@ENV_STEPS")
    path = root / where
    path = path if path.suffix == ".json" else path / "results.json"
    if not path.is_file():
        raise ValueError(f"--pair {spec!r}: no results file {path}")
    variants = json.loads(path.read_text())["variants"]
    if variant not in variants:
        raise ValueError(f"--pair {spec!r}: {path} has no variant {variant!r} (it has: {', '.join(sorted(variants))})")
    return path, variant


def curve_points(path: Path, env_steps: int) -> dict[str, dict]:
    """{seed: point} at ``env_steps`` of a held-out curve file (train/heldout_curves.py); ValueError where a run's
    name has no ``-s<seed>`` ending or its curve has no point there."""
    out = {}
    for name, points in json.loads(path.read_text())["runs"].items():
        m = re.search(r"-s(\d+)$", name)
        at = [p for p in points if int(p["env_steps"]) == env_steps]
        if m is None or not at:
            steps = ", ".join(str(p["env_steps"]) for p in points)
            raise ValueError(f"--pair {path}@{env_steps}: run {name!r} " + (
                "has no -s<seed> ending in its name" if m is None else f"has no point there (its points: {steps})"))
        out[m.group(1)] = at[0]
    return out


def pair_values(root: Path, spec: str) -> Callable[[str], dict[str, float]]:
    """The per-seed values (a function of the metric) of one ``--pair`` side; ValueError naming what is wrong."""
    where, at, steps = spec.rpartition("@")
    if at and where.endswith(".json") and ":" not in steps:
        if not steps.isdigit():
            raise ValueError(f"--pair {spec!r}: expected FOLDER/heldout_curve.json@ENV_STEPS with an integer")
        if not (root / where).is_file():
            raise ValueError(f"--pair {spec!r}: no curve file {root / where}")
        points = curve_points(root / where, int(steps))
        return lambda key: {s: float(p[key]) for s, p in points.items()}
    path, variant = _pair_file(root, spec)
    return lambda key: seed_values(path, variant, key)


def paired(root: Path, a: str, b: str, keys=PAIR_KEYS) -> str:
    """Markdown table of B minus A, paired by training seed, for each of ``keys``: per-seed differences and their
    mean and 95% CI (Student t); A and B as ``FOLDER[/FILE]:VARIANT`` or ``FOLDER/heldout_curve.json@ENV_STEPS``
    under ``root``. ValueError without a common seed."""
    va, vb = pair_values(root, a), pair_values(root, b)
    lines = [f"{b} minus {a}, paired by seed", "", "| metric | A | B | B - A per seed | B - A |", "|---|---|---|---|---|"]
    for key in keys:
        x, y = va(key), vb(key)
        common = sorted(set(x) & set(y), key=int)
        if not common:
            raise ValueError(f"--pair: {a} and {b} share no training seed")
        d = [y[s] - x[s] for s in common]
        cells = [key] + [format_mean_ci(*mean_ci([v[s] for s in common]), digits=3) for v in (x, y)]
        cells += [" / ".join(f"{v:+.3f}" for v in d), format_mean_ci(*mean_ci(d), digits=3)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + f"\n\nseeds: {', '.join(common)}"


def main(argv=None) -> None:
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="python train/ablation_summary.py", description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", type=Path, default=Path("docs/ablation"),
                   help="the folder of the ablation results (default: docs/ablation)")
    p.add_argument("--pair", nargs=2, metavar=("A", "B"), default=None,
                   help="compare two ablations instead, B minus A paired by seed (each FOLDER[/FILE]:VARIANT, or "
                        "FOLDER/heldout_curve.json@ENV_STEPS)")
    a = p.parse_args(argv)
    if not a.root.is_dir():
        p.error(f"--root {a.root}: no such folder")
    if a.pair:
        try:
            print(paired(a.root, *a.pair))
        except ValueError as e:
            p.error(str(e))
        return
    print(summary(a.root))


if __name__ == "__main__":
    main()
