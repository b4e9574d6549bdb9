"""Checks of the actions the faces receive: one clear ValueError naming what was wrong and what is allowed."""

from __future__ import annotations

import numpy as np
import torch


def _array(value, what: str, allowed: str) -> np.ndarray:
    """``value`` as a real-valued numpy array (bool, complex, string and object inputs are refused)."""
    if value is None:
        raise ValueError(f"{what} is None; expected {allowed}")
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} is not numeric ({e}); expected {allowed}") from None
    kinds = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects", "M": "dates",
             "m": "time deltas", "V": "raw bytes"}
    if a.dtype.kind in kinds:
        raise ValueError(f"{what} holds {kinds[a.dtype.kind]} ({value!r}); expected {allowed}")
    return a


def agent_action(agent: str, value, action_mode: str, n_levels: int) -> float:
    """One PettingZoo agent's action as a float: continuous, a weight of shape (1,); discrete, one integer
    level in [0, n_levels - 1] (a scalar or shape (1,))."""
    if action_mode == "discrete":
        allowed = f"one integer level in [0, {n_levels - 1}]"
        a = _array(value, f"action of {agent}", allowed)
        if a.size != 1 or a.ndim > 1 or not np.isfinite(a).all() or a.reshape(-1)[0] != int(a.reshape(-1)[0]):
            raise ValueError(f"action of {agent} must be {allowed}, got {value!r}")
        k = int(a.reshape(-1)[0])
        if not 0 <= k < n_levels:
            raise ValueError(f"action of {agent} must be in [0, {n_levels - 1}], got {value!r}")
        return float(k)
    allowed = "one weight of shape (1,), e.g. np.array([0.5], dtype=np.float32)"
    a = _array(value, f"action of {agent}", allowed)
    if a.shape != (1,):
        raise ValueError(f"action of {agent} must have shape (1,) (one weight), got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action of {agent} is not finite: {value!r}")
    return float(a[0])


def vector_action(value, shape: tuple, what: str = "action") -> np.ndarray:
    """A centralised action of exactly ``shape`` (float64, finite), e.g. the Gymnasium face's (N,)."""
    allowed = f"an array of shape {shape} (one weight per UAV)"
    a = _array(value, what, allowed)
    if a.shape != tuple(shape):
        raise ValueError(f"{what} must have shape {tuple(shape)}, got {a.shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ValueError(f"{what} has non-finite weight(s) at uav index {np.flatnonzero(~np.isfinite(a)).tolist()}")
    return a


def batch_actions(value, shape: tuple) -> torch.Tensor:
    """The batched face's actions [B, N] as a real tensor (the core checks shape and finiteness)."""
    allowed = f"a tensor of weights of shape {tuple(shape)} = (envs, UAVs)"
    if value is None:
        raise ValueError(f"actions is None; expected {allowed}")
    if isinstance(value, torch.Tensor):
        if value.dtype == torch.bool or value.is_complex():
            raise ValueError(f"actions has dtype {value.dtype}; expected {allowed} (real numbers)")
        return value
    return torch.as_tensor(_array(value, "actions", allowed))
