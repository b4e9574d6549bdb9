"""The time-to-target bench: windowed D, the first point at the target, the page, SB3 PPO over SuperSuit."""

import re

import pytest

from marl_vaa.bench import time_to_target as ttt
from marl_vaa.config import load_env_config


def _rows(ds, step=1000):
    return [{"env_steps": step * (i + 1), "D_dB": d, "wall_time_s": 2.0 * (i + 1)} for i, d in enumerate(ds)]


def test_first_evaluation_at_the_target():
    rows = _rows([0.0, 2.0, 4.0, 3.0])
    hit = ttt.reach(rows, 3.0)
    assert hit["reached"] and hit["env_steps"] == 3000 and hit["wall_time_s"] == 6.0 and hit["best_D_dB"] == 4.0
    miss = ttt.reach(rows, 5.0)
    assert not miss["reached"] and miss["env_steps"] is None and miss["final_env_steps"] == 4000


def _fake(reached_sb3: bool) -> dict:
    m = {"cpu_cores": 2, "torch": "2.x", "torch_threads": 1, "load_average": [1.0, 1.0, 1.0]}
    a = {"env_steps_budget": 10000, "num_envs": 32, **ttt.reach(_rows([0.0, 1.0, 5.0]), 3.0),
         "env_steps_per_s": 500.0}
    b = {"env_steps_budget": 10000, "num_envs": 8, "n_steps": 128, "gamma": 0.0,
         **ttt.reach(_rows([0.0, 1.0, 1.0, 5.0 if reached_sb3 else 1.0], step=3000), 3.0), "env_steps_per_s": 50.0}
    d = {"date": "2026-01-01", "machine": m, "machine_after": m, "config": "configs/mappo-paper-8.yaml", "seed": 0,
         "eval_every": 2000, "eval_episodes": 4, "target_D_dB": 3.0, "mappo": a, "sb3_ppo": b}
    d["speedup"] = b["wall_time_s"] / a["wall_time_s"] if reached_sb3 else None
    d["speedup_at_least"] = None if reached_sb3 else b["final_wall_time_s"] / a["wall_time_s"]
    return d


def test_page_states_the_ratio_or_its_lower_bound():
    md = ttt.to_markdown(_fake(True), "cmd")
    assert "**1.3x** sooner" in md and not re.search(r"\bmet\b", md) and "**3.00 dB**" in md
    md = ttt.to_markdown(_fake(False), "cmd")
    assert "at least **1.3x**" in md and "not within 12,000" in md


def test_common_level_is_the_weaker_learners_best():
    d = _fake(False)
    d["mappo"]["curve"], d["sb3_ppo"]["curve"] = _rows([0.0, 1.0, 5.0]), _rows([0.0, 2.0, 1.0], step=3000)
    c = ttt.common_level(d)
    assert c["common_D_dB"] == 2.0 and c["common_mappo"]["env_steps"] == 3000 and c["common_sb3_ppo"]["env_steps"] == 6000
    assert c["common_speedup"] == 4.0 / 6.0
    d.update(c)
    assert "highest D both learners reach (2.00 dB" in ttt.to_markdown(d, "cmd")


def test_sb3_ppo_over_supersuit_logs_a_curve():
    cfg = load_env_config("paper-8", max_cycles=10)
    rows = ttt.sb3_ppo_curve(cfg, num_envs=1, env_steps=64, seed=0, gamma=0.0, n_steps=16, eval_every=32,
                             eval_episodes=2)
    assert [r["env_steps"] for r in rows] == [32, 64] and all(r["wall_time_s"] > 0 for r in rows)
    assert all(-30.0 <= r["D_dB"] <= 20.0 for r in rows)


@pytest.mark.parametrize("frames", [[], ["env.displacement_frame=swarm", "env.shared=phasor", "env.phase_frame=shared"]])
def test_mappo_curve_evaluates_at_the_marks(frames):
    """The curve's policy is evaluated in the scenario it trains in, input frames included."""
    from marl_vaa.train import load_train_config

    tc = load_train_config("configs/mappo-paper-8.yaml", sets=["train.num_envs=2", "train.rollout_steps=10",
                                                               "train.bptt_chunk=5", "env.max_cycles=10"] + frames)
    rows = ttt.mappo_curve(tc, env_steps=60, eval_every=40, eval_episodes=2)
    assert [r["env_steps"] for r in rows] == [40, 60] and rows[0]["wall_time_s"] < rows[1]["wall_time_s"]


@pytest.mark.parametrize("args", [["--mappo-env-steps", "0"], ["--config", "no/such.yaml"]])
def test_bad_input_is_one_line(args):
    with pytest.raises(SystemExit) as e:
        ttt.main(args)
    assert e.value.code == 2
