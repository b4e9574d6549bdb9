"""Where a piece of torch code spends its time: self CPU time per operator, from torch.profiler, grouped.

Used by ``marl-vaa bench --sections split`` for one batched core step: the sin and cos of the
sidelobe search, the matrix products, and the rest (element-wise kernels, reductions, indexing, the
motion and wind models).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Callable

GROUPS = {"aten::sin": "sin + cos", "aten::cos": "sin + cos", "aten::bmm": "matrix products",
          "aten::mm": "matrix products", "aten::matmul": "matrix products", "aten::addmm": "matrix products"}


def op_times(fn: Callable[[], object], calls: int) -> dict[str, float]:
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


def split(fn: Callable[[], object], calls: int, top: int = 10) -> dict:
    """Shares of ``fn``'s self CPU time per group (:data:`GROUPS`, else "rest") and its ``top`` operators."""
    times = op_times(fn, calls)
    total = sum(times.values())
    groups: dict[str, float] = defaultdict(float)
    for k, v in times.items():
        groups[GROUPS.get(k, "rest")] += v
    ranked = sorted(times.items(), key=lambda kv: -kv[1])[:top]
    return {"calls": calls, "total_s": total,
            "groups": {k: v / total for k, v in sorted(groups.items(), key=lambda kv: -kv[1])},
            "top_ops": [{"op": k, "share": v / total} for k, v in ranked]}
