"""Where one batched core step spends its time: self time per torch operator, from torch.profiler.

    python -m marl_vaa.bench.core_split --n 16 --b 64 --steps 200

The step (``SwarmVectorEnv.step``, the bench's scenario) is run ``steps`` times under the profiler
(after a warm-up); the self CPU time of every operator is summed and grouped: the sin and cos of the
sidelobe search, the matrix products, and the rest (element-wise kernels, reductions, indexing, the
motion and wind models). The floor's own work is N x P sin + cos per env-step; the antipodal sampler
needs N x P / 2 of each, so its sin + cos alone cost about half the floor.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import torch

from .timing import set_threads

GROUPS = {"aten::sin": "sin + cos", "aten::cos": "sin + cos", "aten::bmm": "matrix products",
          "aten::mm": "matrix products", "aten::matmul": "matrix products", "aten::addmm": "matrix products"}


def op_times(fn, calls: int) -> dict[str, float]:
    """Self CPU seconds per torch operator over ``calls`` calls of ``fn`` (after one warm-up call)."""
    from torch.profiler import ProfilerActivity, profile

    fn()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(calls):
            fn()
    out: dict[str, float] = defaultdict(float)
    for e in prof.key_averages():
        out[e.key] += e.self_cpu_time_total / 1e6
    return dict(out)


def core_split(n: int = 16, b: int = 64, steps: int = 200) -> dict:
    """Shares of one core step's self CPU time (CPU only): per group and the top operators."""
    from .envsteps import core_side

    fn, _ = core_side(n, b, "cpu")
    times = op_times(fn, steps)
    total = sum(times.values())
    groups: dict[str, float] = defaultdict(float)
    for k, v in times.items():
        groups[GROUPS.get(k, "rest")] += v
    top = sorted(times.items(), key=lambda kv: -kv[1])[:10]
    return {"N": n, "B": b, "steps": steps, "total_s": total,
            "groups": {k: v / total for k, v in sorted(groups.items(), key=lambda kv: -kv[1])},
            "top_ops": [{"op": k, "share": v / total} for k, v in top]}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.core_split", description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=16, choices=(8, 16), help="UAVs per swarm: the paper-N preset (default: 16)")
    p.add_argument("--b", type=int, default=64, help="envs in the batch (default: 64)")
    p.add_argument("--steps", type=int, default=200, help="profiled steps (default: 200, one episode)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    a = p.parse_args(argv)
    if a.n < 1 or a.b < 1 or a.steps < 1:
        p.error("--n, --b and --steps must be positive integers")
    set_threads(a.threads)
    print(json.dumps(core_split(a.n, a.b, a.steps), indent=1))


if __name__ == "__main__":
    main()
