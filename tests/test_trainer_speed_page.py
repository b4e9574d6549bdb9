"""The trainer section of docs/performance.md and its learning curves: ratio line, seed, baselines."""

import json

import pytest

from marl_vaa.bench import envsteps


def _machine(load):
    return {"cpu_cores": 2, "processor": "x86_64", "load_average": load, "torch_threads": 1, "torch": "2.x",
            "python": "3.11", "device": "cpu"}


def _row(config, ratio):
    return {"config": config, "N": 8, "B": 32, "ratio": ratio, "trainer_steps_per_s": 4000.0 * ratio,
            "core_steps_per_s": 4000.0, "rollout_s": 0.3, "core_s": 0.2, "learn_s": 0.1, "oracle_s": 0.01,
            "lstm_share_of_learn": 0.4, "train": {"epochs": 3, "minibatches": 4, "hidden": 32}}


def test_trainer_section_names_the_configs_below_half_the_core():
    data = {"date": "2026-01-01", "machine": _machine([1.0, 1.0, 1.0]), "repeats": 5, "min_time_s": 0.2,
            "trainer": [_row("configs/mappo-paper-8.yaml", 0.6), _row("configs/ppo_la-paper-8.yaml", 0.45)]}
    md = envsteps.to_markdown(data, "python -m marl_vaa.bench --x")
    assert "| mappo-paper-8.yaml | eager | 8 | 32 | 3 x 4 | 32 | 2,400 | 4,000 | 0.60x |" in md
    assert "Trainer / core is 0.60x in 1 of 2 rows and 0.45x for ppo_la-paper-8.yaml" in md
    assert "Target" not in md and "not met" not in md


def test_curves_section_names_the_seed():
    rows = [{"env_steps": 100 * (i + 1), "D_dB": 0.0, "M_dB": 0.0, "reward_mean": 0.0, "wall_time_s": 1.0}
            for i in range(8)]
    cj = {"config": "configs/mappo-paper-8.yaml", "env_steps": 800, "seed": 1, "settings": {"a": {}},
          "machine": _machine([1.0, 1.0, 1.0]), "curves": {"a": rows}}
    md = envsteps._curves_section(cj, "x.json", "table")
    assert md.startswith("### mappo-paper-8.yaml, seed 1") and "seed 1, 800 env steps" in md


def test_curves_baseline_comes_first_and_must_match_the_config(tmp_path):
    from marl_vaa.bench.trainer import curves, main

    rows = [{"env_steps": 100, "D_dB": 1.0, "M_dB": 2.0, "reward_mean": 0.0, "wall_time_s": 1.0}]
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"config": "configs/mappo-paper-8.yaml", "command": "python -m x curves",
                               "curves": {"before": rows}}))
    out = curves("configs/mappo-paper-8.yaml", {}, 100, baselines={"previous": str(old)})
    assert list(out["curves"]) == ["previous"] and out["curves"]["previous"] == rows
    assert "python -m x curves" in out["settings"]["previous"]["from"]
    with pytest.raises(ValueError, match="one curve"):
        curves("configs/ppo_la-paper-8.yaml", {}, 100, baselines={"previous": str(old)})
    with pytest.raises(SystemExit) as e:
        main(["curves", "--config", "configs/mappo-paper-8.yaml", "--setting", "a:", "--baseline", "nofile"])
    assert "NAME=FILE" in str(e.value) and "\n" not in str(e.value)
