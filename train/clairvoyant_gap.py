"""How close the ``clairvoyant`` reference gets to the optimum of the interval-mean D.

    python train/clairvoyant_gap.py [--preset realistic-8] [--envs 8] [--steps 8] [--restarts 16] [--iters 300]

On ``--envs`` swarms over ``--steps`` holds (moderate Dryden, position hold: the preset's scenario),
compares the hold-mean D (the step's trapezoid score) of ``ClairvoyantPolicy()`` (its default starts and Adam steps) with the best
found by a much wider search: ``--restarts`` uniform random starts plus the policy's own answer, each
run for ``--iters`` projected Adam steps at a smaller step size. Prints the mean and the largest gap
in dB (the wider search's D over the policy's). Seeded: same arguments, same numbers.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.algos.references import ClairvoyantPolicy, _hold, _interval_d, interval_optimum  # noqa: E402
from marl_vaa.config import load_env_config  # noqa: E402
from marl_vaa.core import SwarmCore  # noqa: E402


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python train/clairvoyant_gap.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="realistic-8")
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--restarts", type=int, default=16)
    p.add_argument("--iters", type=int, default=300)
    p.add_argument("--seed", type=int, default=5)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    cfg = load_env_config(a.preset, info_oracle=False)
    core = SwarmCore(cfg, a.envs, seed=a.seed)
    core.reset()
    g = torch.Generator().manual_seed(a.seed)
    pol = ClairvoyantPolicy()
    gaps, t_pol = [], 0.0
    for _ in range(a.steps):
        core.step(torch.ones(a.envs, core.N))  # let the wind move the swarm first
        path, _, _ = _hold(core)
        score = _interval_d(core.meter, path.double(), core.phases.double())
        t0 = time.perf_counter()
        w = pol.act(None, None, core, None).double()
        t_pol += time.perf_counter() - t0
        starts = torch.cat([torch.rand(a.envs, a.restarts, core.N, generator=g, dtype=torch.float64), w[:, None]], 1)
        with torch.enable_grad():
            best = interval_optimum(score, starts, iters=a.iters, lr=0.02)
        gaps.append(10 * torch.log10(score(best[:, None])[:, 0] / score(w[:, None])[:, 0]))
    gap = torch.cat(gaps)
    print(f"{a.preset}: clairvoyant vs {a.restarts} random restarts x {a.iters} steps on {a.envs} swarms x {a.steps} "
          f"holds: mean gap {float(gap.mean()):.4f} dB, largest {float(gap.max()):.3f} dB, share of holds within "
          f"0.01 dB {float((gap < 0.01).double().mean()):.3f}; clairvoyant {1e3 * t_pol / a.steps:.0f} ms per decision "
          f"for {a.envs} swarms")


if __name__ == "__main__":
    main()
