"""``marl-vaa compare``: experiment-config validation, a micro experiment end to end, and resumption."""

import copy
import json
from pathlib import Path

import pytest
import torch
import yaml

from marl_vaa import compare
from marl_vaa.evaluate import evaluate_policy
from marl_vaa.experiments import Runner, RunSpec, Scenario, load_experiment, run_finished
from marl_vaa.experiments.ray_runner import make_runner
from marl_vaa.report.comparison import write_report
from conftest import no_eval, no_train, with_overrides

torch.set_num_threads(1)

MICRO = {
    "name": "micro",
    "algos": ["mappo"],
    "fixed_policies": ["static", "phase_rule", "oracle"],
    "presets": ["paper-8"],
    "seeds": [0],
    "torch_threads": 1,
    "train_env": {"motion": "hold", "reward": "db", "max_cycles": 10,
                  "sampler_params": {"n_points": 256, "antipodal": True},
                  "wind": "random", "wind_params": {"types": ["constant", "dryden"], "speed_range": [2.0, 8.0]}},
    "train_budget": {"mappo": {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 1,
                               "total_env_steps": 40, "max_wall_time_s": 120, "oracle_every": 5}},
    "eval": {"episodes": 2, "winds": ["dryden"], "speeds": [5.0], "refined_episodes": 1,
             "refined_sampler": {"coarse_points": 4096, "top_k": 8, "rounds": 4}},
    "generalisation": {"noise": {"position_noise": [0.0, 0.02]}},
    "paper_values": {"swarms": 2},
}


def _exp(**over):
    return load_experiment(data=with_overrides(MICRO, **over))


@pytest.mark.parametrize("key,value,match", [
    ("algos", ["mappo", "a2c"], r"unknown algos \['a2c'\]; allowed: mappo, ppo_la, beamgrad, ppo, ddpg, sac, dqn"),
    ("fixed_policies", ["static", "greedy"], r"unknown fixed_policies \['greedy'\]; allowed: static, phase_rule"),
    ("presets", ["paper-32"], r"unknown presets \['paper-32'\]; allowed: paper-16, paper-8"),
    ("seeds", [0, 0], r"seeds has duplicates"),
    ("seeds", [-1], r"seeds\[\] must be an integer in \[0, 2\*\*32 - 1\], got -1"),
    ("seeds", [2**32], r"seeds\[\] must be an integer in \[0, 2\*\*32 - 1\], got 4294967296"),
    ("eval.winds", ["hurricane"], r"unknown eval.winds \['hurricane'\]; allowed: constant, dryden"),
    ("eval.episodes", 0, r"eval.episodes must be an integer >= 1"),
    ("eval.speeds", [-2.0], r"eval.speeds must hold finite numbers >= 0"),
    ("eval.refined_sampler", {"coarse": 10}, r"unknown eval.refined_sampler key\(s\) \['coarse'\]; allowed: coarse_points"),
    ("eval.env", {"wind": "gust"}, r"unknown eval.env key\(s\) \['wind'\]"),
    ("train_env", {"windd": "gust"}, r"unknown train_env key\(s\) \['windd'\]; allowed: n_uavs"),
    ("train_env.wind", "hurricane", r"train_env on paper-8: unknown wind 'hurricane'; allowed:"),
    ("train_budget", {"sac": {}}, r"train_budget.sac: sac is not in algos"),
    ("train_budget.mappo.learning_rate", 0.1, r"training config for mappo-paper-8-s0 .*unknown mappo hyperparameter\(s\) \['learning_rate'\]"),
    ("generalisation.cross_size", True, r"cross_size needs at least two presets"),
    ("generalisation.cross_wind", ["schedule"], r"unknown generalisation.cross_wind.winds \['schedule'\]"),
    ("generalisation.noise", {"gps": [1.0]}, r"unknown generalisation.noise key\(s\) \['gps'\]; allowed: position_noise, wind_speed_noise"),
    ("generalisation.speed", 7.0, r"generalisation.speed 7.0 must be one of eval.speeds; allowed: 5"),
    ("paper_values.swarms", -1, r"paper_values.swarms must be an integer >= 0"),
    ("trian_env", {}, r"unknown experiment key\(s\) \['trian_env'\]; allowed: name, algos"),
    ("name", "a b", r"name must be a non-empty string"),
])
def test_config_errors_name_the_key_and_the_allowed_values(key, value, match):
    with pytest.raises(ValueError, match=match):
        _exp(**{key: value})


def test_missing_keys_and_set_overrides():
    d = copy.deepcopy(MICRO)
    del d["seeds"]
    with pytest.raises(ValueError, match=r"needs key\(s\) \['seeds'\]"):
        load_experiment(data=d)
    exp = load_experiment(data=MICRO, sets=["eval.episodes=3", "seeds=[1, 2]"])
    assert exp.episodes == 3 and exp.seeds == [1, 2]


def test_training_config_is_base_config_plus_train_env_and_budget():
    exp = _exp(algos=["mappo", "dqn"], **{"train_budget.dqn": {"max_wall_time_s": 7}})
    tc = exp.train_config(RunSpec("dqn", "paper-8", 4), Path("/tmp/x"))
    assert tc.seed == 4 and tc.run_dir == "/tmp/x/runs/dqn-paper-8-s4"
    assert tc.env["wind"] == "random" and tc.env["action_mode"] == "discrete" and tc.env["preset"] == "paper-8"
    assert tc.train["max_wall_time_s"] == 7 and tc.train["num_envs"] == 8  # base kept
    # a single-wind (cross-wind) variant keeps the speed randomisation, fixes the type
    tcw = exp.train_config(RunSpec("mappo", "paper-8", 0, "dryden"), Path("/tmp/x"))
    assert tcw.env["wind_params"]["types"] == ["dryden"] and tcw.run_dir.endswith("mappo-paper-8-wind_dryden-s0")
    # evaluation env: train_env without its wind + the scenario; schedule gets default segments
    cfg = exp.eval_env_config(Scenario("paper-8", "schedule", 4.0))
    assert cfg.wind == "schedule" and cfg.wind_speed == 4.0 and cfg.max_cycles == 10
    assert [s[1] for s in cfg.wind_params["segments"]] == ["constant", "shear", "dryden"]
    assert exp.eval_env_config(Scenario("paper-8", "dryden", 4.0)).wind_params == {"intensity": "moderate"}


def test_micro_experiment_end_to_end_then_reuses_runs_and_cells(tmp_path):
    cfg_path = tmp_path / "micro.yaml"
    cfg_path.write_text(yaml.safe_dump(MICRO))
    out = tmp_path / "out"
    compare.main(["--config", str(cfg_path), "--out", str(out), "--no-progress"])
    report = out / "report.md"
    assert report.is_file()
    text = report.read_text()
    for heading in ("## paper-8", "### D (dB, higher better) by policy and wind type", "### Overall", "## Generalisation",
                    "### Noise robustness", "## The paper's values beside ours", "MAPPO"):
        assert heading in text, heading
    assert "1 training seeds" in text or "over the 1 training seeds" in text
    assert "| mappo-paper-8-s0 | 40 |" in text and "env-step budget (40)" in text
    assert "Compute stored in this folder over all invocations: 1 training runs" in text
    assert f"Produced by `marl-vaa compare --config {cfg_path} --out {out} --no-progress`" in text
    assert "M > 0 dB means a sidelobe stronger than the beam toward the BS" in text and "docs/model.md, section 9" in text
    assert "| UAVs switched off (share) | separation violations" in text  # every cell carries off_fraction
    assert "UAVs switched off: the share of UAVs with a weight below 0.01" in text
    figs = {p.name for p in (out / "figures").glob("*.png")}
    assert {"training_curves_paper-8.png", "d_vs_m_paper-8.png", "speed_paper-8.png", "speed_all_paper-8.png",
            "beam_paper-8.png", "displacement_paper-8.png"} <= figs
    for f in figs:
        assert (out / "figures" / f).stat().st_size > 5000, f
    policy = out / "runs" / "mappo-paper-8-s0" / "policy.pt"
    assert run_finished(policy.parent)
    mtime = policy.stat().st_mtime_ns
    cells = sorted((out / "cells").rglob("*.json"))
    assert len(cells) >= 4 + 2  # 4 policies x 1 scenario, + noise cells, + paper values
    one = json.loads(next(c for c in cells if "mappo" in str(c)).read_text())
    assert one["summary"]["episodes"] == 2 and "M_refined_dB" in one["summary"]
    cell_mtimes = {c: c.stat().st_mtime_ns for c in cells}

    # second run with a trainer and an evaluator that fail: nothing trained, nothing re-evaluated
    exp = load_experiment(cfg_path)
    runner = Runner(exp, out, trainer=no_train, evaluate=no_eval, reference=no_eval, log=lambda s: None)
    times = runner.run()
    write_report(exp, out, runner.cells, times, "marl-vaa compare --config micro.yaml", log=lambda s: None)
    assert policy.stat().st_mtime_ns == mtime
    assert {c: c.stat().st_mtime_ns for c in sorted((out / "cells").rglob("*.json"))} == cell_mtimes
    assert "0 cells evaluated" in report.read_text() and runner.cells.evaluated == 0

    # a changed budget for a finished run is an error, not a silent reuse
    with pytest.raises(SystemExit, match="different config .*train.total_env_steps"):
        compare.main(["--config", str(cfg_path), "--out", str(out), "--no-progress",
                      "--set", "train_budget.mappo.total_env_steps=50"])


def test_shared_oracle_reference_gives_the_same_cell_as_solving_it_per_policy():
    from marl_vaa.config import load_env_config
    from marl_vaa.evaluate import evaluate_policy, reference_trace, resolve_policy

    cfg = load_env_config("paper-8", wind="dryden", wind_speed=6.0, motion="hold", reward="db", max_cycles=8,
                          sampler_params={"n_points": 256, "antipodal": True})
    ref = reference_trace(cfg, episodes=3, seed=11)
    for name in ("phase_rule", "oracle"):
        pol = resolve_policy(name)
        a = evaluate_policy(pol, cfg, episodes=3, seed=11, refined_steps=[], keep_steps=False)["summary"]
        b = evaluate_policy(pol, cfg, episodes=3, seed=11, refined_steps=[], keep_steps=False, reference=ref)["summary"]
        for k in ("D_dB", "M_dB", "reward", "oracle_D_dB", "static_D_dB", "recovery_fraction"):
            assert b[k] == pytest.approx(a[k], abs=1e-6), (name, k)
    other = reference_trace(cfg, episodes=3, seed=12)
    with pytest.raises(ValueError, match="reference is from other episodes"):
        evaluate_policy(resolve_policy("static"), cfg, episodes=3, seed=11, refined_steps=[], reference=other)
    with pytest.raises(ValueError, match=r"expected \(8, 2\) = \(steps, episodes\)"):
        evaluate_policy(resolve_policy("static"), cfg, episodes=2, seed=11, refined_steps=[], reference=ref)


def test_partial_runs_per_preset_then_report_reuses_them(tmp_path):
    d = copy.deepcopy(MICRO)
    d["presets"] = ["paper-8", "paper-16"]
    d["fixed_policies"] = ["static", "phase_rule"]
    d["eval"]["refined_episodes"] = 0
    d["paper_values"] = {"swarms": 0}
    d["generalisation"]["cross_size"] = True
    cfg_path = tmp_path / "two.yaml"
    cfg_path.write_text(yaml.safe_dump(d))
    out = tmp_path / "out"
    with pytest.raises(SystemExit, match=r"--presets paper-32 not in the experiment's presets"):
        compare.main(["--config", str(cfg_path), "--out", str(out), "--presets", "paper-32"])
    compare.main(["--config", str(cfg_path), "--out", str(out), "--presets", "paper-8", "--no-progress"])
    assert (out / "runs" / "mappo-paper-8-s0" / "policy.pt").is_file()
    assert not (out / "runs" / "mappo-paper-16-s0").exists() and not (out / "report.md").exists()
    assert not any("paper-16" in c.name for c in (out / "cells").rglob("*.json"))
    compare.main(["--config", str(cfg_path), "--out", str(out), "--presets", "paper-16", "--no-progress"])
    assert (out / "runs" / "mappo-paper-16-s0" / "policy.pt").is_file()

    # the final pass trains nothing; only the cross-size cells (MAPPO of one size on the other) are new
    seen = []

    def spy(policy, cfg, **k):
        seen.append((getattr(policy, "name", ""), cfg.n_uavs))
        return evaluate_policy(policy, cfg, **k)

    exp = load_experiment(cfg_path)
    runner = Runner(exp, out, trainer=no_train, evaluate=spy, log=lambda s: None)
    times = runner.run()
    assert len(seen) == 2, seen  # MAPPO-8 on 16 and MAPPO-16 on 8, one wind at the reference speed each
    write_report(exp, out, runner.cells, times, "marl-vaa compare", log=lambda s: None)
    assert (out / "report.md").is_file() and "## Generalisation" in (out / "report.md").read_text()
    assert "MAPPO | paper-8 | paper-16" in (out / "report.md").read_text()


def test_publish_report_keeps_the_summary_and_rewrites_figure_links(tmp_path):
    from train import publish_report as pub

    out = tmp_path / "out" / "paper"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "beam_paper-8.png").write_bytes(b"png")
    (out / "experiment.yaml").write_text("name: paper\n")
    (out / "report.md").write_text("# Comparison: paper\n\nconfig in `experiment.yaml` beside this file.\n\n"
                                   "### Overall (x)\n\n| a |\n|---|\n| 1 |\n\n## Figures\n\n"
                                   "![beam](figures/beam_paper-8.png) [figures/beam_paper-8.png](figures/beam_paper-8.png)\n")
    doc = tmp_path / "docs" / "results.md"
    doc.parent.mkdir()
    doc.write_text("# Results\n\nhand-written summary\n\n" + pub.MARKER + "\n\nold report\n")
    pub.main([str(out), str(doc)])
    text = doc.read_text()
    assert "hand-written summary" in text and "old report" not in text and text.count(pub.MARKER) == 1
    assert "![beam](results/paper/beam_paper-8.png) [results/paper/beam_paper-8.png](results/paper/beam_paper-8.png)" in text
    assert "`results/paper/experiment.yaml`" in text and "## Comparison: paper" in text
    assert (tmp_path / "docs" / "results" / "paper" / "beam_paper-8.png").read_bytes() == b"png"
    assert pub.headline(text).startswith("### Overall (x)") and "## Figures" not in pub.headline(text)


def test_cli_help_is_plain_text_with_every_default(capsys):
    with pytest.raises(SystemExit):
        compare.main(["--help"])
    text = capsys.readouterr().out
    assert "``" not in text and ":func:" not in text
    options = [line.split()[0] for line in text.splitlines() if line.startswith("  --")]
    assert options == ["--config", "--out", "--set", "--plan", "--presets", "--reverse", "--executor", "--address",
                       "--resumable-files", "--extend", "--no-progress"]
    for opt in options:
        block = text.split("  " + opt, 1)[1].split("\n  --", 1)[0]
        assert "(default" in block or "(required)" in block, opt


def test_reverse_walks_the_same_cells_last_first(tmp_path):
    d = copy.deepcopy(MICRO)
    d.update(algos=[], fixed_policies=["static", "phase_rule"], paper_values={"swarms": 0})
    d["eval"]["refined_episodes"] = 0
    exp = load_experiment(data=d)
    orders = []
    for reverse in (False, True):
        seen = []

        def spy(policy, cfg, **k):
            seen.append((getattr(policy, "name", ""), cfg.wind, cfg.wind_speed))
            return evaluate_policy(policy, cfg, **k)

        Runner(exp, tmp_path / f"out{reverse}", evaluate=spy, log=lambda s: None, reverse=reverse).run(["paper-8"])
        orders.append(seen)
    assert len(orders[0]) > 1 and orders[1] == orders[0][::-1]
    with pytest.raises(ValueError, match="--reverse is for local workers"):
        make_runner("ray", exp, tmp_path / "out", reverse=True)


def test_a_run_another_worker_trains_is_skipped_and_its_cells_left(tmp_path):
    """A live process's lock on a run: this worker neither trains it nor evaluates its cells; a full run then
    says so in one line instead of writing a report; a lock whose process has gone is taken over."""
    import os
    import subprocess
    import sys

    from marl_vaa.experiments.runs import RunBusy, run_lock

    d = copy.deepcopy(MICRO)
    d["eval"]["refined_episodes"] = 0
    d.update(fixed_policies=["static"], paper_values={"swarms": 0}, generalisation={})
    exp = load_experiment(data=d)
    out = tmp_path / "out"
    run_dir = out / "runs" / "mappo-paper-8-s0"
    lock = run_dir.with_name(run_dir.name + ".lock")
    lock.parent.mkdir(parents=True)
    import socket
    lock.write_text(f"{socket.gethostname()} {os.getpid()}")    # held by a live process: this one
    with pytest.raises(RunBusy, match="being trained by another worker"):
        with run_lock(run_dir):
            pass
    trained, logs = [], []
    runner = Runner(exp, out, trainer=lambda tc, **k: trained.append(tc), log=logs.append)
    runner.run(["paper-8"])
    assert not trained and runner.busy == {"mappo-paper-8-s0"}
    assert any("skipped, being trained by another worker" in s for s in logs)
    assert any("left for a later pass" in s for s in logs)
    assert not (out / "cells" / "mappo-paper-8-s0").exists() and (out / "cells" / "static").is_dir()
    with pytest.raises(ValueError, match="being trained by another worker; their cells were left"):
        Runner(exp, out, trainer=lambda tc, **k: None, log=lambda s: None).run()
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lock.write_text(f"{socket.gethostname()} {int(gone.stdout)}")   # its process has exited
    with run_lock(run_dir):
        assert lock.read_text().endswith(f" {os.getpid()}")
    assert not lock.exists()


def test_the_input_frame_shares_the_oracle_reference():
    from marl_vaa.config import load_env_config
    from marl_vaa.experiments.cells import env_key, reference_config
    plain = load_env_config("realistic-8", motion="drift")
    swarm = plain.replace(displacement_frame="swarm", shared="phasor")
    assert env_key(reference_config(swarm)) == env_key(reference_config(plain))
    assert "displacement_frame" not in env_key(plain) and env_key(swarm)["displacement_frame"] == "swarm"


def test_a_null_budget_drops_an_algorithm_left_out_of_algos():
    exp = _exp(algos=["mappo"], train_budget={"mappo": {"total_env_steps": 400}, "sac": None})
    assert list(exp.train_budget) == ["mappo"]


def test_compare_finds_bundled_experiments_from_any_folder_and_checks_presets_before_planning(tmp_path, monkeypatch,
                                                                                             refuse, capsys):
    from marl_vaa.compare import main

    monkeypatch.chdir(tmp_path)
    main(["--config", "configs/experiments/quick.yaml", "--plan"])
    assert "paper-8" in capsys.readouterr().out
    msg = refuse(main, ["--config", "configs/experiments/quick.yaml", "--plan", "--presets", "paper-32"])
    assert msg == "marl-vaa compare: --presets paper-32 not in the experiment's presets ['paper-8']"
