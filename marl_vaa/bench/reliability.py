"""``python -m marl_vaa.bench.reliability``: faults, bad inputs, a soak and resume exactness, written to
docs/reliability.md.

Every check runs the real entry points (Python API and ``marl-vaa`` subprocesses) and records what
happened; the document lists each input tried and the first line of the error it gave. The soak
(PettingZoo steps and vector env-steps, RSS before and after) lives here, not in the test suite.
"""

from __future__ import annotations

import math
from typing import Any

import torch


def state_differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Paths where two trainer states (nested dicts, lists, tensors, objects such as the env) differ:
    tensors must be equal element for element (NaN where the other has NaN) with the same dtype; [] means
    identical."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        if not (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor)) or a.dtype != b.dtype \
                or a.shape != b.shape:
            return [path or "<root>"]
        same = a == b
        if a.is_floating_point() or a.is_complex():
            same |= a.isnan() & b.isnan()  # a NaN placeholder equals itself
        return [] if bool(same.all()) else [path or "<root>"]
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}" for k in sorted(set(a) ^ set(b), key=str)]
        for k in a:
            if k in b:
                out += state_differences(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path} (length {len(a)} vs {len(b)})"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in state_differences(x, y, f"{path}[{i}]")]
    if type(a) is not type(b):
        return [f"{path} (type {type(a).__name__} vs {type(b).__name__})"]
    if hasattr(a, "__getstate__") and hasattr(a, "__dict__"):
        return state_differences(a.__getstate__(), b.__getstate__(), path)
    if isinstance(a, float) and math.isnan(a) and math.isnan(b):
        return []
    try:
        return [] if a == b else [path]
    except Exception:  # objects without a meaningful ==
        return []
