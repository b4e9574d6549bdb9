"""Training CLI: config validation, run-directory artefacts, and exact resume after a checkpoint."""

import copy

import pytest
import torch

from marl_vaa.runio import torch_load
from conftest import TINY_TRAIN
from marl_vaa.train import load_train_config, train, train_recurrent

torch.set_num_threads(1)

TINY = copy.deepcopy(TINY_TRAIN)


def _cfg(tmp_path, name, **over):
    data = {**TINY, "run_dir": str(tmp_path / name), **over}
    return load_train_config(data=data)


def test_unknown_algorithm_and_bad_hyperparameters_are_clear(tmp_path):
    with pytest.raises(ValueError, match="unknown algorithm 'a2c'; allowed: mappo, ppo_la"):
        _cfg(tmp_path, "x", algo="a2c")
    with pytest.raises(ValueError, match=r"unknown mappo hyperparameter\(s\) \['learning_rate'\]"):
        load_train_config(data={**TINY, "train": {"learning_rate": 0.1}})
    with pytest.raises(ValueError, match=r"\(did you mean 'lr' for 'learning_rate'\?\)"):
        load_train_config(data={**TINY, "train": {"learning_rate": 0.1}})
    with pytest.raises(ValueError, match=r"\(did you mean 'epochs' for 'epoch'\?\)"):
        load_train_config(data={**TINY, "train": {"epoch": 3}})
    with pytest.raises(ValueError, match="gamma must be in"):
        load_train_config(data=TINY, sets=["train.gamma=3"])
    with pytest.raises(ValueError, match="unknown training-config key"):
        load_train_config(data={**TINY, "trian": {}})
    with pytest.raises(ValueError, match="unknown wind"):
        load_train_config(data=TINY, sets=["env.wind=hurricane"])


def test_set_overrides_use_dotted_keys():
    tc = load_train_config(data=TINY, sets=["train.lr=0.01", "env.wind=gust", "env.wind_params={}", "seed=9"])
    assert tc.train["lr"] == 0.01 and tc.env["wind"] == "gust" and tc.seed == 9


def test_run_directory_artefacts(tmp_path):
    tc = _cfg(tmp_path, "run")
    policy = train(tc, progress=False)
    run = tmp_path / "run"
    for f in ("config.yaml", "code_version.txt", "progress.csv", "policy.pt", "checkpoints/latest.pt"):
        assert (run / f).exists(), f
    assert list((run / "tb").glob("events.out.tfevents.*"))
    version = (run / "code_version.txt").read_text()
    assert "marl-vaa" in version and f"torch {torch.__version__}," in version and len(version.splitlines()) == 1
    lines = (run / "progress.csv").read_text().splitlines()
    assert len(lines) == 1 + 4 and lines[0].startswith("update,env_steps,wall_time_s")
    from marl_vaa.algos.policies import load_policy

    pol = load_policy(policy)
    assert pol.meta["env_steps"] == 80 and pol.meta["finished"]
    # no temporary files left behind by the atomic writes
    assert not list(run.rglob("*.tmp"))
    # the saved config trains the same run again elsewhere (its resolved copies are ignored)
    again = load_train_config(run / "config.yaml", sets=[f"run_dir={tmp_path / 'again'}"])
    assert (again.algo, again.seed, again.env, again.train) == (tc.algo, tc.seed, tc.env, tc.train)


def test_resume_after_checkpoint_matches_uninterrupted_run(tmp_path):
    full = _cfg(tmp_path, "full")
    train_recurrent(full, tmp_path / "full", progress=False)
    part = _cfg(tmp_path, "part")
    (tmp_path / "part").mkdir()
    train_recurrent(part, tmp_path / "part", progress=False, stop_after_updates=2)  # "killed" after update 2
    ck = torch_load(tmp_path / "part" / "checkpoints" / "latest.pt")
    assert ck["trainer"]["updates"] == 2
    train_recurrent(part, tmp_path / "part", resume=True, progress=False)
    a = torch_load(tmp_path / "full" / "checkpoints" / "latest.pt")["trainer"]["net"]
    b = torch_load(tmp_path / "part" / "checkpoints" / "latest.pt")["trainer"]["net"]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_resume_without_checkpoint_is_an_error(tmp_path):
    tc = _cfg(tmp_path, "none")
    (tmp_path / "none").mkdir()
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train_recurrent(tc, tmp_path / "none", resume=True, progress=False)


def test_resume_reads_the_saved_config_as_yaml_1_2_and_names_a_broken_one(tmp_path):
    from marl_vaa.train import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("algo: mappo\ntrain: [unclosed\n")
    with pytest.raises(SystemExit) as e:
        main(["--resume", str(run)])
    msg = str(e.value)
    assert "not valid YAML" in msg and str(run / "config.yaml") in msg and "\n" not in msg


def test_code_version_keeps_one_line_per_version_a_run_ran_under(tmp_path, monkeypatch):
    from marl_vaa import artifacts

    artifacts.note_code_version(tmp_path)
    artifacts.note_code_version(tmp_path)            # resumed with the same code: nothing added
    first = (tmp_path / "code_version.txt").read_text().splitlines()
    assert len(first) == 1 and first[0] == artifacts.code_version()
    monkeypatch.setattr(artifacts, "code_version", lambda: "marl-vaa 9 git abc, torch 0.0, Python 3.0")
    artifacts.note_code_version(tmp_path)            # resumed under another torch: the history grows
    assert (tmp_path / "code_version.txt").read_text().splitlines() == first + ["marl-vaa 9 git abc, torch 0.0, Python 3.0"]


def test_a_policy_that_switches_the_swarm_off_is_logged_and_warned_once(tmp_path):
    """progress.csv's off_fraction is the share of UAVs the Beta-mean policy (as evaluated) switches off; the
    first update at >= 0.9 prints one warning line; the evaluation reports the same share per episode."""
    from marl_vaa.artifacts import read_progress
    from marl_vaa.evaluate import evaluate_policy
    from marl_vaa.algos.policies import load_policy
    from marl_vaa.train import prepare_recurrent

    tc = _cfg(tmp_path, "silent", train={**TINY["train"], "action_margin": 0.1, "lr": 1e-9})
    run, lines = tmp_path / "silent", []
    setup = prepare_recurrent(tc, run, log=lines.append)
    head = setup.trainer.net.actor.head
    with torch.no_grad():  # alpha ~ 1, beta ~ 51: Beta mean 0.02, a weight of 0 with the margin
        head.weight.zero_()
        head.bias.copy_(torch.tensor([-20.0, 50.0]))
    policy = train_recurrent(tc, run, progress=False, setup=setup, log=lines.append)
    rows = read_progress(run)
    assert len(rows) == 4 and all(r["off_fraction"] == 1.0 for r in rows)
    warned = [s for s in lines if "switches off 100% of the UAVs" in s]
    assert len(warned) == 1 and "at update 1 (20 env steps)" in warned[0], lines
    res = evaluate_policy(load_policy(policy), tc.env_config(), episodes=2, keep_steps=False)
    assert res["summary"]["off_fraction"] == 1.0 and res["summary"]["D_dB"] < -29

    # with the predictor fitted alone for the first 40 env steps (two updates), the actor there is the rule on a
    # predictor still being fitted: the warning waits for the policy's first update of its own
    pre = _cfg(tmp_path, "pre", train={**TINY["train"], "action_margin": 0.1, "lr": 1e-9, "aux_phasor": 0.5,
                                       "aux_phasor_net": "predictor", "aux_phasor_pretrain": 40})
    lines.clear()
    setup = prepare_recurrent(pre, tmp_path / "pre", log=lines.append)
    head = setup.trainer.net.actor.policy.head
    with torch.no_grad():
        head.weight.zero_()
        head.bias.copy_(torch.tensor([-20.0, 50.0]))
    train_recurrent(pre, tmp_path / "pre", progress=False, setup=setup, log=lines.append)
    assert all(r["off_fraction"] == 1.0 for r in read_progress(tmp_path / "pre"))
    warned = [s for s in lines if "switches off 100% of the UAVs" in s]
    assert len(warned) == 1 and "at update 3 (60 env steps)" in warned[0], lines

    fresh = _cfg(tmp_path, "fresh")  # an untrained policy (Beta mean ~0.5) switches nobody off, and says nothing
    lines.clear()
    train_recurrent(fresh, tmp_path / "fresh", progress=False, log=lines.append)
    assert all(r["off_fraction"] == 0.0 for r in read_progress(tmp_path / "fresh"))
    assert not [s for s in lines if "warning" in s]


def test_resuming_a_finished_run_writes_nothing_and_says_how_to_continue(tmp_path, capsys):
    from marl_vaa.train import main

    tc = _cfg(tmp_path, "done")
    policy = train(tc, progress=False)
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "done").rglob("*") if p.is_file()}
    capsys.readouterr()
    main(["--resume", str(tmp_path / "done"), "--no-progress"])
    out = capsys.readouterr().out
    assert "is already finished: 80 env steps trained, budget train.total_env_steps 80; nothing written" in out
    assert "--set train.total_env_steps=N with N > 80" in out and "policy written" not in out
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "done").rglob("*") if p.is_file()} == stamps
    assert policy.is_file()
    (tmp_path / "done" / "eval").mkdir()
    (tmp_path / "done" / "eval" / "summary.json").write_text("{}")
    main(["--resume", str(tmp_path / "done"), "--no-progress", "--set", "train.total_env_steps=100"])
    assert "holds an evaluation of the policy before this resume" in capsys.readouterr().out


def test_overwrite_names_what_it_removes(tmp_path):
    tc = _cfg(tmp_path, "again")
    train(tc, progress=False)
    lines = []
    train(tc, progress=False, overwrite=True, log=lines.append)
    assert lines[0] == (f"--overwrite: removing the earlier run's config.yaml, code_version.txt, progress.csv, policy.pt, "
                        f"checkpoints, tb from {tmp_path / 'again'}")


def test_resume_rewrites_a_policy_file_older_than_the_final_checkpoint(tmp_path, capsys):
    """A run killed between its last checkpoint and its policy file: --resume writes the final policy."""
    from marl_vaa.artifacts import run_meta
    from marl_vaa.train import main

    tc = _cfg(tmp_path, "late")
    run = tmp_path / "late"
    train(tc, progress=False)
    data = torch.load(run / "policy.pt", weights_only=False)  # as if the policy file were the one of update 2
    data["meta"].update(finished=False, env_steps=40)
    torch.save(data, run / "policy.pt")
    assert not run_meta(run)["finished"]
    capsys.readouterr()
    main(["--resume", str(run), "--no-progress"])
    assert "already finished" not in capsys.readouterr().out
    assert run_meta(run)["finished"] and run_meta(run)["env_steps"] == 80


def test_resume_keeps_every_tensorboard_point(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tc = _cfg(tmp_path, "tbrun")
    run = tmp_path / "tbrun"
    train_recurrent(tc, run, progress=False, stop_after_updates=2)
    train_recurrent(tc, run, resume=True, progress=False)
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    assert [e.step for e in acc.Scalars("beam/D_dB")] == [20, 40, 60, 80]


def test_resume_given_the_policy_file_names_its_run_directory(tmp_path, refuse):
    from marl_vaa.train import main

    policy = train(_cfg(tmp_path, "r"), progress=False)
    assert refuse(main, ["--resume", str(policy)]) == (f"marl-vaa train: --resume {policy}: a file; allowed: the run "
                                                       f"directory that holds it (--resume {policy.parent})")
