"""The trainer section of docs/performance.md can come from its own bench run (``--trainer-json``)."""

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


def test_trainer_json_replaces_the_section_and_names_its_command_and_load(tmp_path):
    page = {"date": "2026-01-01", "machine": _machine([1.0, 1.0, 1.0]), "repeats": 5, "min_time_s": 0.2,
            "trainer": [_row("configs/old.yaml", 0.3)], "command": "python -m marl_vaa.bench --json p.json"}
    trainer = {"date": "2026-01-02", "machine": _machine([3.25, 2.0, 1.5]), "machine_after": _machine([2.5, 2.0, 1.5]),
               "repeats": 7, "command": "python -m marl_vaa.bench --sections trainer --json t.json",
               "trainer": [_row("configs/mappo-paper-8.yaml", 0.6), _row("configs/ppo_la-paper-8.yaml", 0.45)]}
    (tmp_path / "p.json").write_text(json.dumps(page))
    (tmp_path / "t.json").write_text(json.dumps(trainer))
    envsteps.main(["--from-json", str(tmp_path / "p.json"), "--trainer-json", str(tmp_path / "t.json"),
                   "--markdown", str(tmp_path / "p.md")])
    md = (tmp_path / "p.md").read_text()
    assert "old.yaml" not in md and "| mappo-paper-8.yaml | 8 | 32 | 3 x 4 | 32 | 2,400 | 4,000 | 0.60x |" in md
    assert "`python -m marl_vaa.bench --sections trainer --json t.json` on 2026-01-02" in md
    assert "load average** 3.25, 2.0, 1.5 at the start and 2.5, 2.0, 1.5 at the end (best of 7" in md
    assert "met for 1 of 2 configs (not met: ppo_la-paper-8.yaml)" in md
    assert "`python -m marl_vaa.bench --json p.json`" in md  # the rest of the page keeps its own command


def test_trainer_json_needs_from_json():
    with pytest.raises(SystemExit) as e:
        envsteps.main(["--trainer-json", "t.json", "--markdown", "x.md"])
    assert "--from-json" in str(e.value) and "\n" not in str(e.value)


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
