"""docs/training.md's study (train/training_report.py): a tiny experiment trained, evaluated and rendered
end to end, the page's written part kept, and the study's shape checked."""

import json

import pytest
import yaml

from marl_vaa.experiments import load_experiment
from marl_vaa.experiments.training_study import EXPERIMENT, check_study
from marl_vaa.report.training import KEEP_MARKER
from train import training_report

TINY = {"name": "tiny", "algos": ["mappo"], "fixed_policies": ["static", "phase_rule"], "presets": ["paper-8"],
        "seeds": [0, 1], "torch_threads": 1,
        "train_env": {"max_cycles": 10, "sampler_params": {"n_points": 256, "antipodal": True}, "reward": "db",
                      "info_oracle": False},
        "train_budget": {"mappo": {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 1,
                                   "total_env_steps": 60}},
        "eval": {"episodes": 2, "winds": ["dryden"], "speeds": [5.0], "refined_episodes": 0},
        "paper_values": {"swarms": 0}}


def test_the_study_trains_evaluates_and_rewrites_only_the_generated_part(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    doc = tmp_path / "training.md"
    doc.write_text("# old page\n\nold generated table\n\n" + KEEP_MARKER + "\n\n## Written by hand\n\nkept text\n")
    out = tmp_path / "out"
    args = ["--config", str(cfg), "--out", str(out), "--doc", str(doc)]
    training_report.main(args + ["--presets", "paper-8"])  # one worker's part: runs and cells, no page
    assert "old generated table" in doc.read_text()
    assert (out / "runs" / "mappo-paper-8-s1" / "policy.pt").is_file()
    training_report.main(args)
    text = doc.read_text()
    assert text.startswith("# Training results\n\nProduced by `python -m train.training_report --config ")
    assert "old generated table" not in text
    assert text.endswith(KEEP_MARKER + "\n\n## Written by hand\n\nkept text\n")  # the written part, unchanged
    assert text.count(KEEP_MARKER) == 1
    data = json.loads((out / "training_report.json").read_text())
    pols = data["results"]["paper-8"]["policies"]
    m = pols["mappo"]
    assert m["learned"] and set(m["runs"]) == {"0", "1"} and m["estimates"]["D_dB"]["basis"] == "seeds"
    assert all(r["env_steps"] == 60 and r["stop"].startswith("env-step budget") for r in m["runs"].values())
    assert pols["phase_rule"]["estimates"]["D_dB"]["basis"] == "episodes" and not pols["phase_rule"]["learned"]
    d = m["estimates"]["D_dB"]
    row = next(line for line in text.splitlines() if line.startswith("| mappo |"))
    assert f"| {d['mean']:.2f} ± {d['ci']:.2f} |" in row
    assert " / ".join(f"{m['per_seed'][s]:.2f}" for s in ("0", "1")) in row  # D per seed
    assert "Budgets (env steps per run) and seeds: mappo 60 (2 seeds)." in text
    assert (tmp_path / "training_curves_paper-8.png").stat().st_size > 0
    rows = data["results"]["paper-8"]["curves"]["mappo"]
    assert len(rows) == 2 and all("entropy" in r[0] and "approx_kl" in r[0] for r in rows)
    # a second pass reuses every run and cell and writes the same page
    capsys.readouterr()
    training_report.main(args)
    assert "finished run reused" in capsys.readouterr().out
    assert doc.read_text().split("\n", 3)[3] == text.split("\n", 3)[3]  # the same page below the dated header


def test_a_page_without_the_marker_gets_one_and_bad_input_is_one_line(tmp_path):
    bad = dict(TINY, eval={**TINY["eval"], "speeds": [3.0, 6.0]})
    with pytest.raises(ValueError, match="one scenario per preset; tiny has 2 on paper-8"):
        check_study(load_experiment(data=bad))
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(bad))
    with pytest.raises(SystemExit, match=r"^python -m train.training_report: the training study evaluates one"):
        training_report.main(["--config", str(cfg), "--out", str(tmp_path / "o")])
    with pytest.raises(SystemExit, match="no config file at nowhere.yaml"):
        training_report.main(["--config", "nowhere.yaml"])


def test_the_shipped_study_is_one_scenario_per_preset_with_three_seeds():
    exp = load_experiment(EXPERIMENT)
    check_study(exp)
    assert exp.seeds == [0, 1, 2] and exp.presets == ["paper-8", "paper-16"]
    assert {"mappo", "ppo_la", "ppo_la_shared", "ppo", "ddpg", "sac", "dqn"} <= set(exp.learned())


def test_the_committed_page_keeps_its_written_part_under_the_marker():
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "training.md").read_text()
    assert text.count(KEEP_MARKER) == 1
    assert text.index("## What limits the results") < text.index(KEEP_MARKER) < text.index("## Learner variants")
