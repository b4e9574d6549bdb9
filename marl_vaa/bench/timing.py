"""Interleaved timing for the benchmarks: every ratio from sides timed in alternation in one process.

On a shared machine the load changes from second to second, so two rates measured one after the
other can differ by 2x for the same code. :func:`interleaved` times the sides of a comparison in
alternation (A B B A A B ...), several repeats each, and keeps the best (least disturbed) repeat
of each side; :func:`machine` records the load and thread count beside the numbers.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Callable, Optional

import torch


def sync(device) -> None:
    """Wait for queued kernels on ``device`` (a no-op on CPU) so that a timer sees finished work."""
    device = torch.device(device) if device is not None else torch.device("cpu")
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def interleaved(sides: dict[str, tuple[Callable[[], object], int]], repeats: int = 5, min_time: float = 0.2,
                device=None) -> dict[str, dict]:
    """Env-steps/s of each side, timed in alternation.

    ``sides`` maps a name to (fn, env_steps_per_call). Each side is warmed up once; then every
    repeat times each side (order reversed on odd repeats) for at least ``min_time`` seconds
    (whole calls). Returns per side: ``steps_per_s`` (best repeat), ``median_steps_per_s`` and
    ``repeats``.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    names = list(sides)
    for fn, _ in sides.values():
        fn()
    sync(device)
    rates: dict[str, list[float]] = {k: [] for k in names}
    for r in range(repeats):
        for k in (names if r % 2 == 0 else names[::-1]):
            fn, steps = sides[k]
            calls, t0 = 0, time.perf_counter()
            while True:
                fn()
                calls += 1
                sync(device)
                elapsed = time.perf_counter() - t0
                if elapsed >= min_time:
                    break
            rates[k].append(calls * steps / elapsed)
    return {k: {"steps_per_s": max(v), "median_steps_per_s": statistics.median(v), "repeats": repeats}
            for k, v in rates.items()}


def machine(device=None) -> dict:
    """Where the numbers were taken: cores, load average (1, 5, 15 min), torch threads, versions, device."""
    device = torch.device(device) if device is not None else torch.device("cpu")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    out = {
        "cpu_cores": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "load_average": [round(x, 2) for x in load],
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "device": str(device),
    }
    if device.type == "cuda":
        out["gpu"] = torch.cuda.get_device_name(device)
    return out


def timed(fn: Callable[[], object], device=None) -> tuple[object, float]:
    """(fn(), seconds) with the device synchronised before and after."""
    sync(device)
    t0 = time.perf_counter()
    out = fn()
    sync(device)
    return out, time.perf_counter() - t0


def set_threads(n: Optional[int]) -> None:
    """Use ``n`` torch threads (None: leave as is)."""
    if n is not None:
        torch.set_num_threads(int(n))
