"""Intra-op thread count for the single-swarm (B = 1) faces, set only while they compute.

A B = 1 step works on tensors of a few dozen elements: extra torch intra-op threads gain nothing and,
on a busy machine, cost a lot (each op waits for the whole thread pool; on a loaded 2-core machine a
paper-8 step with 2 threads is several times slower than with 1). ``torch.set_num_threads`` is process-global,
so the faces switch to their own count around each ``reset`` / ``step`` / ``state`` call and restore the
caller's count afterwards: the caller's training code keeps its setting. The switch is not thread-safe:
another Python thread running torch ops during a step runs with the face's count; pass
``num_threads=None`` to a face to leave torch's setting alone.
"""

from __future__ import annotations

import functools
from contextlib import contextmanager
from typing import Optional

import torch

DEFAULT_THREADS = 1  #: intra-op threads of the B = 1 faces while they step


@contextmanager
def intra_op_threads(n: Optional[int]):
    """Run the block with ``torch.set_num_threads(n)`` and restore the previous count; ``None``: no change."""
    prev = torch.get_num_threads()
    if n is None or n == prev:
        yield
        return
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(prev)


def check_threads(n) -> Optional[int]:
    """Validate a face's ``num_threads`` argument: a positive int or None."""
    if n is None:
        return None
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"num_threads must be a positive integer or None (leave torch's setting), got {n!r}")
    return n


def scoped_threads(method):
    """Decorator for face methods: run under ``self.num_threads`` intra-op threads."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with intra_op_threads(getattr(self, "num_threads", DEFAULT_THREADS)):
            return method(self, *args, **kwargs)

    return wrapper
