"""Where a piece of torch code spends its time: self CPU time per operator, from torch.profiler, grouped.

Used by ``marl-vaa bench --sections split`` for one batched core step: the sin and cos of the
sidelobe search, the matrix products, the compiled sidelobe kernel (``sidelobe_kernel: compiled``),
and the rest (element-wise kernels, reductions, indexing, the motion and wind models).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Callable

GROUPS = {"aten::sin": "sin + cos", "aten::cos": "sin + cos", "aten::bmm": "matrix products",
          "aten::mm": "matrix products", "aten::matmul": "matrix products", "aten::addmm": "matrix products"}
#: profiler names of a torch.compile'd graph (its call, and the region around it)
COMPILED_PREFIXES = ("## Call CompiledFxGraph", "Torch-Compiled Region")
COMPILED = "compiled kernel"


def group_of(op: str) -> str:
    """The group of a profiler operator name (:data:`GROUPS`, the compiled kernel, else "rest")."""
    return COMPILED if op == COMPILED or op.startswith(COMPILED_PREFIXES) else GROUPS.get(op, "rest")


def op_times(fn: Callable[[], object], calls: int) -> dict[str, float]:
    """Self CPU seconds per torch operator over ``calls`` calls of ``fn`` (after one warm-up call)."""
    from torch.profiler import ProfilerActivity, profile

    fn()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(calls):
            fn()
    out: dict[str, float] = defaultdict(float)
    for e in prof.key_averages():
        out[COMPILED if group_of(e.key) == COMPILED else e.key] += e.self_cpu_time_total / 1e6
    return dict(out)


def split(fn: Callable[[], object], calls: int, top: int = 10) -> dict:
    """Shares of ``fn``'s self CPU time per group (:data:`GROUPS`, else "rest") and its ``top`` operators."""
    times = op_times(fn, calls)
    total = sum(times.values())
    groups: dict[str, float] = defaultdict(float)
    for k, v in times.items():
        groups[group_of(k)] += v
    ranked = sorted(times.items(), key=lambda kv: -kv[1])[:top]
    return {"calls": calls, "total_s": total,
            "groups": {k: v / total for k, v in sorted(groups.items(), key=lambda kv: -kv[1])},
            "top_ops": [{"op": k, "share": v / total} for k, v in ranked]}
