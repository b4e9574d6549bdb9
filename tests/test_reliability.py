"""Faults and bad input: Ctrl-C at chosen points resumes exactly, damaged checkpoints fall back, run
directories are never silently mixed, failed resumes write nothing, files get normal permissions."""

import copy
import os
import stat

import pytest
import torch
import yaml

from marl_vaa.artifacts import atomic_write_bytes, atomic_write_text, torch_load
from marl_vaa.bench.reliability import state_differences
from conftest import TINY_TRAIN
from marl_vaa.train import load_train_config, main as train_main, train

torch.set_num_threads(1)

TINY = {**copy.deepcopy(TINY_TRAIN), "checkpoint_every": 3, "torch_threads": 1}


def _tc(tmp_path, name, **over):
    return load_train_config(data={**TINY, "run_dir": str(tmp_path / name), **over})


def _final_state(run_dir):
    return torch_load(run_dir / "checkpoints" / "latest.pt")["trainer"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run's final trainer state and learning curve."""
    d = tmp_path_factory.mktemp("ref")
    train(_tc(d, "full"), progress=False)
    rows = torch_load(d / "full" / "checkpoints" / "latest.pt")["progress"]
    return _final_state(d / "full"), rows, d / "full"


def _interrupt_on_call(monkeypatch, owner, name, k, after=False):
    """Raise KeyboardInterrupt at the k-th call of owner.name (before it runs, or right after)."""
    real = getattr(owner, name)
    calls = {"n": 0}

    def wrapped(*a, **kw):
        calls["n"] += 1
        if calls["n"] == k and not after:
            raise KeyboardInterrupt
        out = real(*a, **kw)
        if calls["n"] == k and after:
            raise KeyboardInterrupt
        return out

    monkeypatch.setattr(owner, name, wrapped)
    return calls


@pytest.mark.parametrize("where", ["rollout step 15", "optimiser step 3", "after checkpoint write", "first step"])
def test_ctrl_c_anywhere_resumes_exactly(tmp_path, monkeypatch, reference, where):
    import marl_vaa.train as tr
    from marl_vaa.envs.vector import SwarmVectorEnv

    ref_state, ref_rows, _ = reference
    if where == "rollout step 15":  # in the second update's rollout (10 steps per update)
        _interrupt_on_call(monkeypatch, SwarmVectorEnv, "step", 15)
    elif where == "optimiser step 3":  # mid-learning of the second update, parameters half updated
        _interrupt_on_call(monkeypatch, torch.optim.Adam, "step", 3, after=True)
    elif where == "after checkpoint write":  # between latest.pt and progress.csv of update 3
        _interrupt_on_call(monkeypatch, tr, "write_csv", 1)
    else:
        _interrupt_on_call(monkeypatch, SwarmVectorEnv, "step", 1)
    tc = _tc(tmp_path, "part")
    with pytest.raises(SystemExit) as e:
        train(tc, progress=False)
    assert e.value.code == 130
    monkeypatch.undo()
    ck = torch_load(tmp_path / "part" / "checkpoints" / "latest.pt")
    t = ck["trainer"]
    assert t["global_step"] == t["updates"] * 20  # an update boundary, never a partial update
    assert len(ck["progress"]) == t["updates"]
    assert (tmp_path / "part" / "progress.csv").read_text().count("\n") == 1 + t["updates"]
    assert (tmp_path / "part" / "policy.pt").exists()
    train(tc, resume_dir=tmp_path / "part", progress=False)
    assert state_differences(ref_state, _final_state(tmp_path / "part")) == []
    rows = torch_load(tmp_path / "part" / "checkpoints" / "latest.pt")["progress"]
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("wall_time_s", "SPS")} for r in rs]
    assert strip(rows) == strip(ref_rows)


def test_damaged_latest_checkpoint_falls_back_to_previous_naming_it(tmp_path, capsys, reference):
    tc = _tc(tmp_path, "run", checkpoint_every=1)
    run = tmp_path / "run"
    train(tc, progress=False, resume_dir=None)
    ck = run / "checkpoints"
    assert (ck / "previous.pt").exists()
    prev_updates = torch_load(ck / "previous.pt")["trainer"]["updates"]
    data = (ck / "latest.pt").read_bytes()
    (ck / "latest.pt").write_bytes(data[: len(data) // 2])  # truncated
    tc2 = load_train_config(data={**TINY, "run_dir": str(run), "train": {**TINY["train"], "total_env_steps": 100}})
    train(tc2, resume_dir=run, progress=False)
    out = capsys.readouterr().out
    assert f"{ck / 'latest.pt'} is not a readable checkpoint" in out and "previous.pt" in out
    assert prev_updates == 3 and torch_load(ck / "latest.pt")["trainer"]["updates"] == 5
    # both copies damaged: one clear line naming them
    (ck / "latest.pt").write_bytes(os.urandom(300))
    (ck / "previous.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match=r"marl-vaa train: .*latest.pt is not a readable checkpoint.*previous.pt"):
        train_main(["--resume", str(run), "--no-progress"])


def test_rerun_into_existing_run_dir_refuses_unless_overwrite(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, "run_dir": str(tmp_path / "run"),
                                   "train": {**TINY["train"], "total_env_steps": 20}}))
    train_main(["--config", str(cfg), "--no-progress"])
    out = capsys.readouterr().out
    assert "stopped: env-step budget reached" in out and "env-steps/s" in out
    before = {p: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("*") if p.is_file()}
    with pytest.raises(SystemExit, match="already holds a run .*--resume .*--overwrite"):
        train_main(["--config", str(cfg), "--no-progress", "--set", "train.lr=0.01"])
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("*") if p.is_file()} == before
    train_main(["--config", str(cfg), "--no-progress", "--overwrite"])
    assert len(list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))) == 1  # no mixed TensorBoard logs


def test_failed_resume_with_set_writes_nothing(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, "run_dir": str(tmp_path / "run"),
                                   "train": {**TINY["train"], "total_env_steps": 20}}))
    train_main(["--config", str(cfg), "--no-progress"])
    run = tmp_path / "run"
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    for bad, match in ((["env.n_uavs=16"], "cannot change env.n_uavs"),
                       (["env.wind_params.intensity=extreme"], "intensity"),
                       (["train.hidden=32"], "cannot change train.hidden"),
                       (["train.total_env_steps=0"], "total_env_steps")):
        with pytest.raises(SystemExit, match=match):
            train_main(["--resume", str(run), "--no-progress", *sum((["--set", s] for s in bad), [])])
        assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before, bad
    # a plain resume (with a larger budget) still works afterwards
    train_main(["--resume", str(run), "--no-progress", "--set", "train.total_env_steps=40"])
    assert torch_load(run / "checkpoints" / "latest.pt")["trainer"]["global_step"] == 40


def test_atomic_writes_respect_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_write_bytes(tmp_path / "b.bin", b"x")
        os.umask(0o002)
        atomic_write_text(tmp_path / "c.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "b.bin").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "c.txt").stat().st_mode) == 0o664


# ---------------------------------------------------------------------- the faces: bad input
def _pz():
    import marl_vaa

    return marl_vaa.parallel_env(preset="paper-8", max_cycles=5, sampler_params={"n_points": 256, "antipodal": True})


def test_faces_refuse_use_before_reset():
    import numpy as np

    from marl_vaa.envs.gym_env import VAACentralisedEnv
    from marl_vaa.envs.vector import SwarmVectorEnv

    env = _pz()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before state\(\)"):
        env.state()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step({a: np.array([0.5]) for a in env.possible_agents})
    venv = SwarmVectorEnv(num_envs=2, max_cycles=5, sampler_params={"n_points": 256, "antipodal": True})
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        venv.step(torch.ones(2, 8))
    genv = VAACentralisedEnv(max_cycles=5, sampler_params={"n_points": 256, "antipodal": True})
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        genv.step(np.ones(8))


@pytest.mark.parametrize("bad, match", [
    (None, "action of uav_0 is None"),
    (0.5, r"must have shape \(1,\).*got shape \(\)"),
    ([[0.5]], r"must have shape \(1,\).*got shape \(1, 1\)"),
    ([True], "holds booleans"),
    ([0.5 + 0.5j], "holds complex numbers"),
    (["0.5"], "holds strings"),
    ([float("nan")], "not finite"),
])
def test_parallel_env_refuses_bad_actions(bad, match):
    import numpy as np

    env = _pz()
    env.reset(seed=0)
    acts = {a: np.array([0.5], dtype=np.float32) for a in env.agents}
    acts["uav_0"] = bad
    with pytest.raises(ValueError, match=match):
        env.step(acts)
    env.step({a: np.array([0.5], dtype=np.float32) for a in env.agents})  # still usable afterwards


def test_step_none_and_bad_batches_are_clear():
    import numpy as np

    from marl_vaa.envs.gym_env import VAACentralisedEnv
    from marl_vaa.envs.vector import SwarmVectorEnv

    env = _pz()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must be a dict \{agent: action\}.*got NoneType"):
        env.step(None)
    venv = SwarmVectorEnv(num_envs=2, max_cycles=5, sampler_params={"n_points": 256, "antipodal": True})
    venv.reset(seed=0)
    for bad, match in ((None, "actions is None"), (torch.ones(2, 8, dtype=torch.bool), "dtype torch.bool"),
                       (torch.ones(2, 8, dtype=torch.complex64), "complex"), ([["a"] * 8] * 2, "strings"),
                       (torch.ones(8), r"shape \(2, 8\)")):
        with pytest.raises(ValueError, match=match):
            venv.step(bad)
    genv = VAACentralisedEnv(max_cycles=5, sampler_params={"n_points": 256, "antipodal": True})
    genv.reset(seed=0)
    for bad, match in ((None, "action is None"), (np.ones((1, 8)), r"shape \(8,\), got \(1, 8\)"),
                       (np.ones(8, dtype=bool), "booleans"), (np.ones(8) * 1j, "complex")):
        with pytest.raises(ValueError, match=match):
            genv.step(bad)


# ---------------------------------------------------------------------- evaluate: bad files, wrong scenario
def test_evaluate_random_or_truncated_file_is_one_clear_line(tmp_path, reference):
    from marl_vaa.evaluate import main as eval_main

    rnd = tmp_path / "random.pt"
    rnd.write_bytes(os.urandom(2000))
    with pytest.raises(SystemExit, match=r"^marl-vaa evaluate: .*random.pt is not a readable policy file") as e:
        eval_main([str(rnd), "--no-progress"])
    assert "\n" not in str(e.value)
    good = reference[2] / "policy.pt"
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:500])
    with pytest.raises(SystemExit, match=r"cut.pt is not a readable policy file \(truncated: the archive ends early"):
        eval_main([str(cut), "--no-progress"])


def test_evaluate_policy_for_another_swarm_or_observation_names_both(tmp_path, reference):
    from marl_vaa.evaluate import main as eval_main

    good = reference[2] / "policy.pt"
    small = ["--episodes", "1", "--no-progress", "--set", "max_cycles=2", "--set",
             "sampler_params={n_points: 256, antipodal: true}"]
    with pytest.raises(SystemExit, match=r"trained for 8 UAVs / obs_dim \d+, scenario has 16 UAVs / obs_dim \d+"):
        eval_main([str(good), "--scenario", "paper-16", *small])
    with pytest.raises(SystemExit, match=r"trained for 8 UAVs / obs_dim (\d+), scenario has 8 UAVs / obs_dim (?!\1)"):
        eval_main([str(good), "--scenario", "paper-8", "--set", "observation=paper", *small])


# ---------------------------------------------------------------------- help text
@pytest.mark.parametrize("module", ["marl_vaa.train", "marl_vaa.evaluate", "marl_vaa.quickstart", "marl_vaa.demo",
                                    "marl_vaa.bench.envsteps"])
def test_help_is_plain_text_with_every_option_described_with_its_default(module, capsys):
    import importlib
    import re

    with pytest.raises(SystemExit):
        importlib.import_module(module).main(["--help"])
    out = capsys.readouterr().out
    assert "``" not in out and ":func:" not in out
    opts = out.split("options:\n", 1)[1].split("\n\n", 1)[0]
    entries = re.split(r"\n(?=  -)", opts)
    assert len(entries) >= 4
    for e in entries:
        if e.strip().startswith("-h, --help"):
            continue
        assert "default" in e, e


def test_top_level_help_lists_command_help(capsys):
    from marl_vaa.cli import COMMANDS, main

    main(["--help"])
    out = capsys.readouterr().out
    assert "marl-vaa COMMAND --help" in out and all(c in out for c in COMMANDS)


@pytest.mark.parametrize("module", ["marl_vaa.evaluate", "marl_vaa.demo"])
def test_help_names_every_shipped_preset(module, capsys):
    import importlib

    from marl_vaa.config import preset_names

    with pytest.raises(SystemExit):
        importlib.import_module(module).main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert preset_names() and all(name in out for name in preset_names())


def test_cli_prints_a_warning_as_one_line(tmp_path, capsys):
    from marl_vaa.cli import main

    main(["evaluate", "consensus_rule", "--scenario", "realistic-8", "--episodes", "1", "--no-progress",
          "--set", "max_cycles=2", "--set", "sampler_params={n_points: 256, antipodal: true}",
          "--out", str(tmp_path / "ev")])
    err = capsys.readouterr().err
    assert "marl-vaa evaluate: warning: consensus_rule reads the swarm's shared mean phasor" in err
    assert "RuntimeWarning" not in err and "policy.act(" not in err


def test_evaluate_missing_scenario_yaml_names_the_file(tmp_path):
    from marl_vaa.evaluate import main as eval_main

    missing = tmp_path / "nothere.yaml"
    msg = (rf"--scenario {missing}: no such file \(allowed: a preset, .*realistic-8, an existing env YAML file, "
           r"a training config or a run directory\)")
    with pytest.raises(SystemExit, match=msg):
        eval_main(["static", "--scenario", str(missing), "--episodes", "1", "--no-progress"])
