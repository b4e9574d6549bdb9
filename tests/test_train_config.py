"""Training configs: parsed once into typed objects, every bad value refused at load with one line."""

from pathlib import Path

import pytest
import yaml

from marl_vaa.algos.ppo import PPOConfig
from marl_vaa.config import EnvConfig
from marl_vaa.train import SB3Settings, load_train_config


def _write(tmp_path, text, name="cfg.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_env_and_train_are_parsed_once_into_typed_objects(tiny_train):
    tc = load_train_config(data=tiny_train)
    env, ppo = tc.env_config(), tc.ppo_config()
    assert isinstance(env, EnvConfig) and isinstance(ppo, PPOConfig)
    assert tc.env_config() is env and tc.ppo_config() is ppo  # no re-parsing
    assert (env.n_uavs, env.max_cycles, ppo.wiring, ppo.num_envs) == (8, 12, "mappo", 2)
    assert tc.to_dict()["env"] == tiny_train["env"]  # the mappings as written are what a run saves
    with pytest.raises(ValueError, match="not a Stable-Baselines3 algorithm"):
        tc.sb3_settings()


def test_sb3_settings_are_split_into_run_size_and_constructor_arguments(tiny_train):
    pytest.importorskip("stable_baselines3")
    tc = load_train_config(data={**tiny_train, "algo": "sac", "train": {"num_envs": 4, "total_env_steps": 64,
                                                                         "learning_starts": 8, "gamma": 0.9}})
    assert tc.sb3_settings() == SB3Settings(num_envs=4, total_env_steps=64, max_wall_time_s=840.0,
                                            hyperparams={"learning_starts": 8, "gamma": 0.9})


@pytest.mark.parametrize("text, match", [
    ("algo: mappo\nenv: {preset: paper-8\n", r"cfg.yaml: not valid YAML"),
    ("- algo: mappo\n", r"cfg.yaml: expected a mapping of training config fields.*got a YAML list"),
    ("mappo\n", r"cfg.yaml: expected a mapping .*got a YAML str"),
])
def test_broken_files_give_one_line(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        load_train_config(_write(tmp_path, text))


@pytest.mark.parametrize("sets, match", [
    (["train.gamma=high"], r"gamma must be in \[0, 1\] \(a number\), got 'high'"),
    (["train.gae_lambda='0.9'"], r"gae_lambda must be in \[0, 1\] \(a number\), got '0.9'"),
    (["train.gamma=true"], r"gamma must be in \[0, 1\]"),
    (["train.value_norm=yes_please"], r"value_norm must be true or false, got 'yes_please'"),
    (["train.adv_norm=1"], r"adv_norm must be true or false, got 1"),
    (["train.lr=fast"], r"lr must be a finite number > 0, got 'fast'"),
    (["torch_threads=two"], r"torch_threads must be an integer >= 1 or null.*got 'two'"),
    (["torch_threads=-1"], r"torch_threads must be an integer >= 1 or null.*got -1"),
    (["torch_threads=0"], r"torch_threads must be an integer >= 1"),
    (["torch_threads=true"], r"torch_threads must be an integer >= 1"),
    (["run_dir=5"], r"run_dir must be a folder path \(a string\) or null.*got 5"),
    (["run_dir=[a]"], r"run_dir must be a folder path"),
    (["seed=1.5"], r"seed must be an integer in \[0, 2\*\*63 - 1\], got 1.5"),
    (["algo=ppo", "seed=4294967296"], r"seed of an SB3 run \(ppo\) must be an integer in \[0, 2\*\*32 - 1\], got 4294967296"),
    (["seed=-1"], r"seed must be an integer in \[0, 2\*\*63 - 1\], got -1"),
    (["checkpoint_every=true"], r"checkpoint_every must be an integer >= 1"),
    (["env=3"], r"env must be a mapping of settings, got 3"),
    (["env.agent_id=maybe"], r"agent_id must be true or false, got 'maybe'"),
    (["env.info_oracle=0"], r"info_oracle must be true or false, got 0"),
    (["env.n_uavs=10000"], r"n_uavs must be <= \d+, got 10000: .*time and memory per step"),
    (["env.wind=gust", "env.wind_params={gust_amplitude: -2}"], r"wind_params for wind 'gust': gust_amplitude"),
    (["algo=[mappo]"], r"unknown algorithm \['mappo'\]; allowed: mappo, ppo_la, beamgrad, ppo, ddpg, sac, dqn"),
])
def test_bad_values_fail_at_load_naming_the_field(tiny_train, sets, match):
    with pytest.raises(ValueError, match=match) as e:
        load_train_config(data=tiny_train, sets=sets)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("algo, train, match", [
    ("ppo", {"n_step": 64}, r"unknown sb3 ppo hyperparameter\(s\) \['n_step'\]; allowed: .*n_steps"),
    ("ppo", {"gamma": "0.9"}, r"sb3 ppo gamma must be a number, got '0.9'"),
    ("ppo", {"gamma": 1.5}, r"sb3 ppo gamma must be in \[0, 1\], got 1.5"),
    ("ppo", {"n_steps": 0}, r"sb3 ppo n_steps must be >= 1, got 0"),
    ("ppo", {"learning_rate": -0.1}, r"sb3 ppo learning_rate must be > 0"),
    ("ppo", {"normalize_advantage": "no"}, r"sb3 ppo normalize_advantage must be true/false, got 'no'"),
    ("ppo", {"num_envs": 0}, r"sb3 ppo num_envs must be >= 1"),
    ("ppo", {"total_env_steps": 1.5}, r"sb3 ppo total_env_steps must be an integer, got 1.5"),
    ("sac", {"buffer_size": "big"}, r"sb3 sac buffer_size must be an integer, got 'big'"),
    ("sac", {"train_freq": [4, "step", 1]}, r"sb3 sac train_freq must be an integer or a pair \[an integer, a string\]"),
    ("sac", {"ent_coef": []}, r"sb3 sac ent_coef must be a string or a number"),
    ("sac", {"action_noise": 0.1}, r"sb3 sac action_noise must be null \(other values only from Python\), got 0.1"),
    ("ddpg", {"action_noise_sigma": -1}, r"sb3 ddpg action_noise_sigma must be >= 0"),
    ("dqn", {"exploration_fraction": 2}, r"sb3 dqn exploration_fraction must be in \[0, 1\]"),
    ("dqn", {"policy_kwargs": [64, 64]}, r"sb3 dqn policy_kwargs must be a mapping or null"),
])
def test_sb3_settings_fail_at_load_not_after_training(tiny_train, tmp_path, algo, train, match):
    pytest.importorskip("stable_baselines3")
    with pytest.raises(ValueError, match=match):
        load_train_config(data={**tiny_train, "algo": algo, "train": train, "run_dir": str(tmp_path / "run")})
    assert not (tmp_path / "run").exists()


def test_sb3_action_mode_mismatch_fails_at_load(tiny_train):
    pytest.importorskip("stable_baselines3")
    with pytest.raises(ValueError, match=r"sb3 sac needs action_mode='continuous'"):
        load_train_config(data={**tiny_train, "algo": "sac", "train": {}}, sets=["env.action_mode=discrete"])
    ok = load_train_config(data={**tiny_train, "algo": "dqn", "train": {"train_freq": [4, "step"]}})
    assert ok.sb3_settings().hyperparams == {"train_freq": [4, "step"]}


def test_every_shipped_training_config_loads():
    from marl_vaa.train import read_config_dir

    paths = sorted(read_config_dir().glob("*.yaml"))
    assert len(paths) >= 12
    for p in paths:
        data = yaml.safe_load(p.read_text())
        if data["algo"] in ("ppo", "ddpg", "sac", "dqn"):
            pytest.importorskip("stable_baselines3")
        assert load_train_config(p).algo == data["algo"]


# ---------------------------------------------------------------------------- the commands print one line
def test_train_cli_refuses_bad_config_without_a_traceback_or_a_run_directory(tmp_path, monkeypatch, refuse):
    from marl_vaa import train

    monkeypatch.chdir(tmp_path)
    bad = _write(tmp_path, "algo: mappo\nenv: [\n")
    assert refuse(train.main, ["--config", str(bad)]).startswith(f"marl-vaa train: {bad}: not valid YAML")
    good = _write(tmp_path, yaml.safe_dump({"algo": "mappo", "env": {"preset": "paper-8"}}), "good.yaml")
    msg = refuse(train.main, ["--config", str(good), "--set", "torch_threads=two"])
    assert "torch_threads must be an integer >= 1" in msg
    msg = refuse(train.main, ["--config", str(good), "--set", "env.wind=dryden", "--set", "env.wind_params.intensity=x"])
    assert "wind_params for wind 'dryden'" in msg
    assert not (tmp_path / "runs").exists()


def test_evaluate_and_demo_clis_refuse_bad_overrides_in_one_line(tmp_path, monkeypatch, refuse):
    from marl_vaa import demo, evaluate

    monkeypatch.chdir(tmp_path)
    assert "n_uavs must be an integer >= 2" in refuse(evaluate.main, ["static", "--set", "n_uavs=1"])
    assert "the value is not valid YAML" in refuse(evaluate.main, ["static", "--set", "wind=[dryden"])
    assert "agent_id must be true or false" in refuse(demo.main, ["--set", "agent_id=2"])
    assert "--set expects KEY=VALUE" in refuse(demo.main, ["--set", "wind"])
    assert not any(tmp_path.iterdir())


def test_run_dir_placeholders_follow_seed_and_preset_overrides():
    tc = load_train_config("configs/mappo-paper-8.yaml", sets=["seed=2", "env.preset=paper-16"])
    assert str(tc.resolved_run_dir()) == "runs/mappo-paper-16-s2"
    assert str(load_train_config("configs/ppo_la_shared-paper-8.yaml").resolved_run_dir()) == "runs/ppo_la_shared-paper-8-s0"
    assert str(load_train_config("configs/mappo-paper-8.yaml", sets=["run_dir=out/r"]).resolved_run_dir()) == "out/r"
    with pytest.raises(ValueError, match=r"unknown placeholder\(s\) \{oops\}; allowed: \{algo\}, \{preset\}, \{seed\}"):
        load_train_config("configs/mappo-paper-8.yaml", sets=["run_dir=runs/{oops}"])
    with pytest.raises(ValueError, match="allowed placeholders"):
        load_train_config("configs/mappo-paper-8.yaml", sets=["run_dir=runs/{seed"])


def test_an_output_path_that_is_a_file_is_refused_in_one_line(tmp_path, monkeypatch, refuse):
    from marl_vaa import compare, evaluate, quickstart, train

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("mine")
    assert "--out afile: not a folder; allowed" in refuse(evaluate.main, ["static", "--out", "afile"])
    assert "(its parent afile is a file)" in refuse(evaluate.main, ["static", "--out", "afile/x"])
    assert "--out afile: not a folder" in refuse(quickstart.main, ["--out", "afile"])
    assert "run_dir afile: not a folder" in refuse(train.main, ["--config", "configs/mappo-paper-8.yaml",
                                                                "--set", "run_dir=afile"])
    assert "--out afile: not a folder" in refuse(compare.main, ["--config", "configs/experiments/quick.yaml",
                                                                "--out", "afile"])
    assert (tmp_path / "afile").read_text() == "mine"


def test_an_empty_output_folder_name_is_refused_not_replaced_by_the_default(tmp_path, monkeypatch, refuse):
    from marl_vaa import compare, demo, evaluate, quickstart

    monkeypatch.chdir(tmp_path)
    empty = "--out: an empty folder name; allowed: a folder path"
    assert empty in refuse(evaluate.main, ["static", "--out", "", "--no-progress"])
    assert empty in refuse(quickstart.main, ["--out", " "])
    assert empty in refuse(compare.main, ["--config", "configs/experiments/quick.yaml", "--out", ""])
    assert empty in refuse(demo.main, ["--out", ""])
    assert not any(tmp_path.iterdir())


def test_evaluate_refuses_to_replace_an_evaluation_of_another_scenario(tmp_path, monkeypatch, refuse, capsys):
    import json

    from marl_vaa import evaluate

    monkeypatch.chdir(tmp_path)
    args = ["phase_rule", "--episodes", "2", "--no-progress", "--set", "max_cycles=3", "--out", "ev"]
    evaluate.main(args)
    first = capsys.readouterr().out
    assert first.startswith("phase_rule on 8 UAVs, constant wind at 5 m/s, motion drift, beam timing decision, "
                            "reward ratio, 2 episodes (seed 1000003): D ")
    summary = (tmp_path / "ev" / "summary.json").read_text()
    evaluate.main(args)  # the same evaluation again: the same numbers, rewritten
    assert json.loads((tmp_path / "ev" / "summary.json").read_text())["episodes"] == json.loads(summary)["episodes"]
    msg = refuse(evaluate.main, args + ["--set", "wind_speed=12"])
    assert "--out ev already holds an evaluation of phase_rule on 8 UAVs, constant wind at 5 m/s" in msg
    assert "--overwrite" in msg
    before = (tmp_path / "ev" / "summary.json").read_text()
    capsys.readouterr()
    evaluate.main(args + ["--set", "wind_speed=12", "--overwrite"])
    assert "constant wind at 12 m/s" in capsys.readouterr().out
    assert (tmp_path / "ev" / "summary.json").read_text() != before


def test_evaluate_takes_env_keys_as_in_a_training_config_and_names_a_run_policy_files_folder(tmp_path, monkeypatch,
                                                                                           refuse, capsys):
    import json

    from marl_vaa import evaluate

    monkeypatch.chdir(tmp_path)
    base = ["phase_rule", "--episodes", "1", "--no-progress", "--set", "max_cycles=3"]
    evaluate.main(base + ["--set", "env.wind_speed=12", "--out", "ev"])
    out = capsys.readouterr().out
    assert "constant wind at 12 m/s" in out and "1 episode (seed" in out and "+-" not in out
    assert json.loads((tmp_path / "ev" / "summary.json").read_text())["summary"]["wind_speed"] == 12.0
    assert "the scenario's preset is --scenario, e.g. --scenario paper-16" in refuse(
        evaluate.main, base + ["--set", "preset=paper-16"])
    run = tmp_path / "runs" / "r"  # a run's own policy file evaluates into its folder, as the run directory does
    run.mkdir(parents=True)
    (run / "config.yaml").write_text("algo: mappo\n")
    (run / "policy.pt").write_bytes(b"")
    assert evaluate.default_out(str(run / "policy.pt")) == run / "eval" == evaluate.default_out(str(run))
    assert evaluate.default_out("elsewhere/mine.pt") == Path("out/eval/mine")
    assert evaluate.default_out("phase_rule") == Path("out/eval/phase_rule")
    assert evaluate.policy_source(str(run / "policy.pt")) == evaluate.policy_source(str(run)) == str(run.resolve())
    assert "--set gives wind_speed both as wind_speed and as env.wind_speed" in refuse(
        evaluate.main, base + ["--set", "env.wind_speed=3", "--set", "wind_speed=5"])
    assert "--set train...: a training setting, not the scenario's" in refuse(evaluate.main, base + ["--set", "train.lr=3"])
    assert "--seed must be an integer in [0, 2**63 - 1], got -1" in refuse(evaluate.main, base + ["--seed", "-1"])


def test_evaluate_retarget_runs_a_mappo_policy_on_another_swarm_size(tmp_path, monkeypatch, refuse, capsys, tiny_train):
    from marl_vaa import evaluate
    from marl_vaa.train import train

    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    train(load_train_config(data={**tiny_train, "run_dir": str(run)}), progress=False)
    args = [str(run), "--scenario", "paper-16", "--set", "max_cycles=3", "--episodes", "2", "--no-progress"]
    assert "marl-vaa evaluate --retarget" in refuse(evaluate.main, args)
    evaluate.main(args + ["--retarget", "--out", "e16"])
    assert capsys.readouterr().out.startswith("mappo on 16 UAVs,")
    evaluate.main(["phase_rule", "--retarget", "--episodes", "2", "--set", "max_cycles=3", "--no-progress"])


def test_evaluate_reruns_an_evaluation_written_before_the_scenario_was_stored(tmp_path, monkeypatch, refuse, capsys):
    import json

    from marl_vaa import evaluate

    monkeypatch.chdir(tmp_path)
    args = ["phase_rule", "--episodes", "2", "--no-progress", "--set", "max_cycles=3", "--out", "ev"]
    evaluate.main(args)
    path = tmp_path / "ev" / "summary.json"
    data = json.loads(path.read_text())
    del data["summary"]["scenario"], data["summary"]["policy_source"]  # as written by an earlier version
    path.write_text(json.dumps(data))
    evaluate.main(args)  # the same evaluation: rewritten
    assert "scenario" in json.loads(path.read_text())["summary"]
    assert "already holds" in refuse(evaluate.main, ["static"] + args[1:])  # another policy


def test_run_directories_built_from_an_output_folder_with_braces_are_taken_literally(tmp_path):
    from marl_vaa.train import literal_run_dir

    tc = load_train_config("configs/mappo-paper-8.yaml", sets=[f"run_dir={literal_run_dir(tmp_path / 'o{x}/runs/a')}"])
    assert tc.resolved_run_dir() == tmp_path / "o{x}" / "runs" / "a"


def test_evaluate_keeps_a_users_own_csv_and_refuses_an_unwritable_folder(tmp_path, monkeypatch, refuse):
    from marl_vaa import evaluate

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "steps.csv").write_text("my,data\n")
    msg = refuse(evaluate.main, ["static", "--episodes", "2", "--no-progress", "--out", "mine"])
    assert "unknown origin (it has steps.csv, which this would replace, and no summary.json)" in msg
    assert (tmp_path / "mine" / "steps.csv").read_text() == "my,data\n"
    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr("tempfile.mkdtemp", lambda **kw: (_ for _ in ()).throw(PermissionError(1, "Permission denied")))
    msg = refuse(evaluate.main, ["static", "--out", str(locked / "x")])
    assert f"cannot write in {locked} (Permission denied); allowed: a folder you can write to" in msg


def test_evaluate_scenario_can_be_a_run_directory_or_a_training_config(tmp_path, monkeypatch, capsys, tiny_train, refuse):
    from marl_vaa import evaluate
    from marl_vaa.train import train

    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    train(load_train_config(data={**tiny_train, "run_dir": str(run)}), progress=False)
    capsys.readouterr()
    evaluate.main(["phase_rule", "--scenario", str(run), "--episodes", "2", "--no-progress", "--out", "a"])
    assert capsys.readouterr().out.startswith("phase_rule on 8 UAVs, dryden wind at 5 m/s, motion hold, beam timing "
                                              "decision, reward db,")
    evaluate.main(["phase_rule", "--scenario", "configs/mappo-realistic-8.yaml", "--set", "max_cycles=3",
                   "--episodes", "2", "--no-progress", "--out", "b"])  # the bundled file, from any folder
    assert "beam timing interval" in capsys.readouterr().out
    assert "a folder without config.yaml" in refuse(evaluate.main, ["phase_rule", "--scenario", str(tmp_path)])


def test_a_hyperparameter_at_the_top_level_is_pointed_to_train(tiny_train):
    with pytest.raises(ValueError, match=r"\(learning_rate is a hyperparameter: train.lr\)"):
        load_train_config(data=tiny_train, sets=["learning_rate=0.1"])


def test_resume_of_an_sb3_run_says_how_to_start_it_again(tmp_path, refuse):
    from marl_vaa import train

    run = tmp_path / "sb3run"
    tc = load_train_config("configs/ppo-paper-8.yaml", sets=[f"run_dir={run}"])
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(tc.to_dict()))
    msg = refuse(train.main, ["--resume", str(run)])
    assert "a ppo run keeps no exact resumable state (SB3)" in msg
    assert (f"start it again with marl-vaa train --config {run / 'config.yaml'} --set run_dir={run} --overwrite"
            in msg)  # the run's own folder (its saved run_dir may be relative to another directory)


def test_evaluate_names_a_policy_that_cannot_act_before_the_output_folder(tmp_path, monkeypatch, refuse):
    from conftest import TINY_TRAIN
    from marl_vaa import evaluate
    from marl_vaa.train import train

    monkeypatch.chdir(tmp_path)
    train(load_train_config(data={**TINY_TRAIN, "run_dir": "run"}), progress=False)
    evaluate.main(["run", "--episodes", "1", "--no-progress", "--set", "max_cycles=3"])  # writes run/eval
    # another swarm size: the policy's misfit is named, not the folder holding the first evaluation
    msg = refuse(evaluate.main, ["run", "--episodes", "1", "--no-progress", "--scenario", "paper-16"])
    assert "policy mappo was trained for 8 UAVs / obs_dim" in msg and "already holds" not in msg
    # a path that does not exist is named as one, not as an unknown preset
    msg = refuse(evaluate.main, ["phase_rule", "--episodes", "1", "--scenario", "runs/nope", "--out", "ev"])
    assert msg.startswith("marl-vaa evaluate: --scenario runs/nope: no such file (allowed: a preset, paper-16")
    assert "run directory" in msg and not (tmp_path / "ev").exists()


def test_demo_and_evaluate_take_a_thread_count(refuse):
    from marl_vaa import demo, evaluate

    assert "--threads must be >= 1, got 0" in refuse(demo.main, ["--threads", "0"])
    assert "--threads must be >= 1, got 0" in refuse(evaluate.main, ["phase_rule", "--threads", "0"])
