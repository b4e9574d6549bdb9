"""Shared test helpers: one torch thread, the checkout root, a tiny training config and a CLI runner.

Tests stay fast (seconds each) on a shared 2-core machine: tiny tensors gain nothing from extra
torch threads, so the whole session uses one.
"""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent  #: the checkout (configs/, docs/, marl_vaa/)

#: a recurrent-PPO training config small enough to train in about a second
TINY_TRAIN = {
    "algo": "mappo",
    "seed": 3,
    "env": {"preset": "paper-8", "wind": "dryden", "wind_params": {"intensity": "moderate"}, "motion": "hold",
            "max_cycles": 12, "info_oracle": False, "sampler_params": {"n_points": 256, "antipodal": True},
            "reward": "db"},
    "train": {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 2, "total_env_steps": 80,
              "max_wall_time_s": 600, "oracle_every": 5},
    "checkpoint_every": 1,
}


def pytest_configure(config):
    torch.set_num_threads(1)


@pytest.fixture
def tiny_train() -> dict:
    """A fresh deep copy of :data:`TINY_TRAIN` (edit it freely)."""
    return copy.deepcopy(TINY_TRAIN)


def cli_error(main, argv, capsys) -> str:
    """Run a command's ``main(argv)`` that must refuse its input; return the one-line message it exits
    with, after checking that nothing like a traceback was printed."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    out = capsys.readouterr()
    assert "Traceback" not in out.err + out.out
    msg = str(e.value.code)
    assert msg and "\n" not in msg.strip(), msg
    return msg


@pytest.fixture
def refuse(capsys):
    """``refuse(main, argv)`` -> the one-line error of a command given bad input (see :func:`cli_error`)."""
    return lambda main, argv: cli_error(main, argv, capsys)


def no_train(*a, **k):
    """A trainer for a comparison that must reuse its finished runs."""
    raise AssertionError("train must not be called for a finished run")


def no_eval(*a, **k):
    """An evaluator for a comparison that must reuse its cached cells."""
    raise AssertionError("cached cells must not be re-evaluated")


def with_overrides(base: dict, **over) -> dict:
    """A deep copy of ``base`` with dotted keys set (``eval.episodes=3``); a value of None removes the key."""
    import copy

    d = copy.deepcopy(base)
    for k, v in over.items():
        cur = d
        keys = k.split(".")
        for kk in keys[:-1]:
            cur = cur.setdefault(kk, {})
        if v is None:
            cur.pop(keys[-1], None)
        else:
            cur[keys[-1]] = v
    return d
