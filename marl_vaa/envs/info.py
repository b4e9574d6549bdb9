"""The per-step info of every face: one list of keys, the same keys and types at reset and on every step.

Ecosystem wrappers (TorchRL's ``PettingZooWrapper``, BenchMARL, RLlib) build their info specs from the
reset info, so a key may never appear or vanish mid-episode. The PettingZoo (parallel and AEC)
and Gymnasium faces report exactly :func:`info_keys` of their config, ``SwarmVectorEnv`` always all of
:data:`INFO_KEYS` as tensors ``[B]`` (plus ``final_obs`` / ``final_state``):

- ``D_dB``, ``M_dB``, ``oracle_D_dB``, ``static_D_dB``, ``penalty``, ``D_decision_dB``,
  ``M_decision_dB``: float (dB, or the p0 penalty);
  without the amplitude oracle (``info_oracle=False``) ``oracle_D_dB`` is left out of the dict infos
  (a NaN there would fail Gymnasium's determinism check, NaN != NaN) and NaN in the vector env;
- ``separation_violations``: int (UAV pairs closer than d_min);
- ``TimeLimit.truncated``: bool, True on the step that reaches ``max_cycles`` (Stable-Baselines3
  bootstraps the value there, also through SuperSuit, which merges truncation into ``done``). At
  ``reset`` of the PettingZoo faces it repeats the flag of the step that ended the previous episode (False at
  the first reset and after a reset mid-episode): SuperSuit's vector env overwrites the last step's
  info with the reset info, and a False there would hide the truncation from SB3. Gymnasium and
  vector-env resets give False.
"""

from __future__ import annotations

import torch

METRIC_KEYS = ("D_dB", "M_dB", "oracle_D_dB", "static_D_dB", "separation_violations", "penalty", "D_decision_dB",
               "M_decision_dB")
TRUNCATION_KEY = "TimeLimit.truncated"
INFO_KEYS = METRIC_KEYS + (TRUNCATION_KEY,)
INT_KEYS = ("separation_violations",)


def info_keys(config) -> tuple[str, ...]:
    """The keys of every info dict of the PettingZoo and Gymnasium faces built from ``config``."""
    return tuple(k for k in INFO_KEYS if config.info_oracle or k != "oracle_D_dB")


def metrics_info(core, env: int = 0, truncated: bool = False) -> dict:
    """The info dict of env ``env`` of a SwarmCore (keys :func:`info_keys`) as floats, an int and a bool."""
    m = core.metrics
    out = {k: (int(getattr(m, k)[env]) if k in INT_KEYS else float(getattr(m, k)[env]))
           for k in info_keys(core.config) if k in METRIC_KEYS}
    out[TRUNCATION_KEY] = bool(truncated)
    return out


def metrics_info_batch(core, truncated: torch.Tensor) -> dict:
    """The info of all B envs as tensors ``[B]`` on the core's device (``TimeLimit.truncated`` bool)."""
    m = core.metrics
    out = {k: getattr(m, k) for k in METRIC_KEYS}
    out[TRUNCATION_KEY] = truncated.to(torch.bool)
    return out
