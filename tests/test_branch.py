"""Kept checkpoints (``checkpoint_keep_every``) and new runs branched from them (``marl-vaa train --branch``)."""

import copy
import csv

import pytest
import torch
import yaml

from conftest import TINY_TRAIN
from marl_vaa.runio import torch_load
from marl_vaa.train import BRANCH_CHANGEABLE, load_train_config, main, train

torch.set_num_threads(1)

STEPS = 20  # env steps per update of TINY_TRAIN (2 envs x 10 steps); 4 updates in all


def _run(tmp_path, name, **over):
    data = {**copy.deepcopy(TINY_TRAIN), "run_dir": str(tmp_path / name), "checkpoint_every": 10,
            "checkpoint_keep_every": 2 * STEPS, **over}
    train(load_train_config(data=data), progress=False)
    return tmp_path / name


def _rows(run):
    with open(run / "progress.csv") as f:
        return [{k: v for k, v in r.items() if k not in ("wall_time_s", "SPS")} for r in csv.DictReader(f)]


def _net(run):
    return torch_load(run / "checkpoints" / "latest.pt")["trainer"]["net"]


def test_kept_checkpoints_are_written_at_each_multiple_and_hold_that_update(tmp_path):
    run = _run(tmp_path, "src")
    kept = sorted(p.name for p in (run / "checkpoints").glob("step-*.pt"))
    assert kept == ["step-000000040.pt", "step-000000080.pt"]
    ck = torch_load(run / "checkpoints" / "step-000000040.pt")
    assert ck["trainer"]["updates"] == 2 and ck["trainer"]["global_step"] == 2 * STEPS
    assert len(ck["progress"]) == 2
    # without the setting only latest.pt and previous.pt are kept
    plain = _run(tmp_path, "plain", checkpoint_keep_every=None)
    assert not list((plain / "checkpoints").glob("step-*.pt"))


def test_a_branch_with_nothing_changed_continues_exactly_as_its_run(tmp_path, capsys):
    src = _run(tmp_path, "src")
    new = tmp_path / "branch"
    main(["--branch", str(src / "checkpoints" / "step-000000040.pt"), "--set", f"run_dir={new}", "--no-progress"])
    assert _rows(new) == _rows(src)  # the history up to the branch, then the same updates again
    a, b = _net(src), _net(new)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    saved = yaml.safe_load((new / "config.yaml").read_text())
    assert saved["branched_from"]["env_steps"] == 2 * STEPS and saved["branched_from"]["update"] == 2
    assert saved["branched_from"]["checkpoint"].endswith("step-000000040.pt")
    # the branch's own saved config trains and resumes like any run's
    again = load_train_config(new / "config.yaml", sets=[f"run_dir={tmp_path / 'again'}"])
    assert again.train == load_train_config(src / "config.yaml").train


def test_a_branch_changes_what_the_trainer_reads_each_update(tmp_path):
    src = _run(tmp_path, "src")
    new = tmp_path / "branch"
    main(["--branch", str(src / "checkpoints" / "step-000000040.pt"), "--set", f"run_dir={new}",
          "--set", "train.ent_coef=0.5", "--set", "train.epochs=1", "--no-progress"])
    rows, before = _rows(new), _rows(src)
    assert rows[:2] == before[:2] and rows[2:] != before[2:]  # same history, a different continuation
    saved = yaml.safe_load((new / "config.yaml").read_text())
    assert saved["train"]["ent_coef"] == 0.5 and saved["train_resolved"]["epochs"] == 1
    # resuming the branch keeps its record of where it started
    main(["--resume", str(new), "--set", f"train.total_env_steps={6 * STEPS}", "--no-progress"])
    saved = yaml.safe_load((new / "config.yaml").read_text())
    assert len(_rows(new)) == 6 and saved["branched_from"]["update"] == 2


def test_a_branch_ends_the_predictors_pretraining_early(tmp_path):
    """``aux_phasor_pretrain`` is read at every update: a branch from a checkpoint inside the pretraining may end it
    there, and the policy learns from the next update on (in its source run the predictor is still fitted alone)."""
    pred = {**TINY_TRAIN["train"], "aux_phasor": 0.5, "aux_phasor_net": "predictor", "actor_prior": "prediction",
            "aux_phasor_pretrain": 3 * STEPS}
    src = _run(tmp_path, "src", train=pred)
    new = tmp_path / "branch"
    main(["--branch", str(src / "checkpoints" / "step-000000040.pt"), "--set", f"run_dir={new}",
          "--set", f"train.aux_phasor_pretrain={2 * STEPS}", "--no-progress"])
    rows, before = _rows(new), _rows(src)
    assert rows[:2] == before[:2]
    assert before[2]["approx_kl"] == "" and rows[2]["approx_kl"] != ""  # fitted alone there; the policy learns here
    assert rows[3]["approx_kl"] != "" and before[3]["approx_kl"] != ""
    assert yaml.safe_load((new / "config.yaml").read_text())["train"]["aux_phasor_pretrain"] == 2 * STEPS
    # up to the branch the two settings did the same, so the branch is the run trained with the new one throughout
    fresh = _run(tmp_path, "fresh", train={**pred, "aux_phasor_pretrain": 2 * STEPS})
    assert _rows(fresh) == rows
    a, b = _net(fresh), _net(new)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_branch_may_set_a_new_sidelobe_schedule(tmp_path):
    """M's weight in the reward is set from ``sidelobe_weight_schedule`` at every update: a branch may give another
    schedule, or none (then the env's own ``sidelobe_weight``)."""
    src = _run(tmp_path, "src", train={**TINY_TRAIN["train"], "sidelobe_weight_schedule": [[0, 1.0], [20, 0.0]]})
    ck = str(src / "checkpoints" / "step-000000040.pt")
    main(["--branch", ck, "--set", f"run_dir={tmp_path / 'b'}", "--set",
          "train.sidelobe_weight_schedule=[[40, 1.0], [80, 0.0]]", "--no-progress"])
    rows, before = _rows(tmp_path / "b"), _rows(src)
    assert rows[:2] == before[:2] and [r["sidelobe_weight"] for r in before[2:]] == ["0.0", "0.0"]
    assert [float(r["sidelobe_weight"]) for r in rows[2:]] == [1.0, 0.5]  # at 40 and 60 env steps of the new one
    main(["--branch", ck, "--set", f"run_dir={tmp_path / 'c'}", "--set", "train.sidelobe_weight_schedule=null",
          "--no-progress"])
    dropped = _rows(tmp_path / "c")
    assert dropped[2]["sidelobe_weight"] == ""
    # the env's own weight, 1: the update after the branch is rewarded as the first branch's (weight 1 there too)
    assert dropped[2]["reward_mean"] == rows[2]["reward_mean"] != before[2]["reward_mean"]


def test_a_branch_may_count_the_schedule_from_the_policys_start(tmp_path):
    """``sidelobe_schedule_from`` is read at every update: a run whose pretraining has passed its schedule may be
    branched with the schedule counted from the end of the pretraining instead."""
    pred = {**TINY_TRAIN["train"], "aux_phasor": 0.5, "aux_phasor_net": "predictor", "actor_prior": "prediction",
            "aux_phasor_pretrain": 2 * STEPS, "sidelobe_weight_schedule": [[0, 1.0], [STEPS, 0.0]]}
    src = _run(tmp_path, "src", train=pred)
    new = tmp_path / "branch"
    main(["--branch", str(src / "checkpoints" / "step-000000040.pt"), "--set", f"run_dir={new}",
          "--set", "train.sidelobe_schedule_from=policy", "--no-progress"])
    rows, before = _rows(new), _rows(src)
    assert rows[:2] == before[:2]
    assert [float(r["sidelobe_weight"]) for r in before] == [1.0, 0.0, 0.0, 0.0]
    assert [float(r["sidelobe_weight"]) for r in rows[2:]] == [1.0, 0.0]  # 0 and 20 env steps into the policy's


def test_branch_refusals_are_one_line(tmp_path, refuse):
    src = _run(tmp_path, "src")
    ck = str(src / "checkpoints" / "step-000000040.pt")
    msg = refuse(main, ["--branch", ck, "--set", f"run_dir={tmp_path / 'b'}", "--set", "env.motion=drift"])
    assert "--branch cannot change env.motion" in msg and "allowed on a branch: train.total_env_steps" in msg
    msg = refuse(main, ["--branch", ck, "--set", f"run_dir={tmp_path / 'b'}", "--set", "train.hidden=16"])
    assert "--branch cannot change train.hidden" in msg
    msg = refuse(main, ["--branch", ck])  # run_dir would be the source run's own folder
    assert "give it its own, --set run_dir=DIR" in msg and not (tmp_path / "b").exists()
    msg = refuse(main, ["--branch", ck, "--set", f"run_dir={src}", "--overwrite"])
    assert "give it its own" in msg and (src / "checkpoints" / "step-000000040.pt").is_file()
    msg = refuse(main, ["--branch", str(src), "--set", f"run_dir={tmp_path / 'b'}"])
    assert "a folder; allowed: a checkpoint file" in msg and "step-000000040.pt, step-000000080.pt" in msg
    msg = refuse(main, ["--branch", str(src / "checkpoints" / "nope.pt"), "--set", f"run_dir={tmp_path / 'b'}"])
    assert "no such checkpoint file" in msg
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    msg = refuse(main, ["--branch", str(tmp_path / "junk.pt"), "--set", f"run_dir={tmp_path / 'b'}"])
    assert "is not a readable checkpoint" in msg
    msg = refuse(main, ["--branch", ck, "--resume", str(src)])
    assert "give --branch CHECKPOINT alone" in msg
    # a held key whose new value would be invalid with the saved ones is refused as held, not as that value
    msg = refuse(main, ["--branch", ck, "--set", f"run_dir={tmp_path / 'b'}", "--set", "env.wind=constant"])
    assert "--branch cannot change env.wind" in msg
    # a budget the checkpoint has already passed writes nothing
    msg = refuse(main, ["--branch", ck, "--set", f"run_dir={tmp_path / 'b'}", "--set", f"train.total_env_steps={STEPS}"])
    assert "the checkpoint is at 40 env steps, past the budget" in msg and "N > 40" in msg
    assert not (tmp_path / "b").exists()


def test_a_branch_at_its_checkpoints_budget_writes_that_policy(tmp_path):
    """A kept checkpoint's policy, as a run to evaluate: --branch with the budget at the checkpoint's env steps."""
    from marl_vaa.algos.policies import load_policy

    src = _run(tmp_path, "src")
    new = tmp_path / "at40"
    main(["--branch", str(src / "checkpoints" / "step-000000040.pt"), "--set", f"run_dir={new}",
          "--set", f"train.total_env_steps={2 * STEPS}", "--no-progress"])
    assert len(_rows(new)) == 2
    net = load_policy(new).net.state_dict()
    kept = torch_load(src / "checkpoints" / "step-000000040.pt")["trainer"]["net"]
    assert all(torch.equal(net[k], kept[k]) for k in net)
    assert any(not torch.equal(net[k], _net(src)[k]) for k in net)  # not the source's final networks
    assert all(k.startswith(("train.", "checkpoint", "torch_threads", "run_dir")) for k in BRANCH_CHANGEABLE)


@pytest.mark.parametrize("bad", [0, -5, 1.5, True, "10k"])
def test_checkpoint_keep_every_is_validated(bad):
    with pytest.raises(ValueError, match=r"checkpoint_keep_every must be an integer >= 1 \(env steps\) or null"):
        load_train_config(data={**TINY_TRAIN, "checkpoint_keep_every": bad})


def test_resume_refuses_a_held_key_before_validating_its_new_value(tmp_path, refuse):
    src = _run(tmp_path, "src")
    msg = refuse(main, ["--resume", str(src), "--set", "env.wind=constant"])
    assert "--resume cannot change env.wind" in msg


def test_checkpoint_keep_every_is_refused_for_sb3_runs():
    with pytest.raises(ValueError, match="checkpoint_keep_every keeps checkpoints of mappo.*a ppo run \\(SB3\\) keeps none"):
        load_train_config(data={"algo": "ppo", "env": {"preset": "paper-8"}, "checkpoint_keep_every": 1000})


def test_a_checkpoint_evaluates_as_the_policy_at_that_point(tmp_path):
    """``marl-vaa evaluate RUN/checkpoints/*.pt``: the run's policy at that point of training."""
    from marl_vaa.evaluate import default_out, evaluate_policy, resolve_policy
    from marl_vaa.algos.policies import load_policy

    src = _run(tmp_path, "src")
    final, last = load_policy(src), resolve_policy(str(src / "checkpoints" / "latest.pt"))
    mid = resolve_policy(str(src / "checkpoints" / "step-000000040.pt"))
    assert mid.meta["env_steps"] == 2 * STEPS and mid.meta["finished"] is False
    assert mid.meta["checkpoint"].endswith("step-000000040.pt") and last.meta["env_steps"] == 4 * STEPS
    assert mid.meta["env"] == final.meta["env"] and mid.meta["obs_dim"] == final.meta["obs_dim"]
    from marl_vaa.config import EnvConfig

    cfg = EnvConfig.from_dict(final.meta["env"])
    a, b, c = (evaluate_policy(p, cfg, episodes=2, keep_steps=False)["summary"] for p in (final, last, mid))
    assert all(a[k] == b[k] for k in ("D_dB", "M_dB", "reward"))  # latest.pt is the finished run's policy
    assert a["D_dB"] != c["D_dB"]  # the policy two updates earlier acts otherwise
    assert default_out(str(src / "checkpoints" / "step-000000040.pt")) == src / "eval-step-000000040"


def test_marl_vaa_evaluate_takes_a_checkpoint(tmp_path, capsys, refuse):
    from marl_vaa.evaluate import main as evaluate

    src = _run(tmp_path, "src")
    evaluate([str(src / "checkpoints" / "step-000000040.pt"), "--episodes", "2", "--no-progress"])
    assert (src / "eval-step-000000040" / "summary.json").is_file() and not (src / "eval").exists()
    assert "wrote" in capsys.readouterr().out
    (tmp_path / "junk.pt").write_bytes(b"not a policy")
    msg = refuse(evaluate, [str(tmp_path / "junk.pt"), "--episodes", "2", "--no-progress"])
    assert "junk.pt is not a readable policy file" in msg
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    msg = refuse(evaluate, [str(tmp_path / "other.pt"), "--episodes", "2", "--no-progress"])
    assert "not a policy file" in msg


def test_a_held_out_curve_over_the_kept_checkpoints(tmp_path, refuse, monkeypatch):
    """``marl-vaa evaluate RUN --checkpoints``: each kept checkpoint on the same episodes, read back on a rerun."""
    import json

    import marl_vaa.evaluate as curve
    from marl_vaa.evaluate import evaluate_policy, main as evaluate, resolve_policy

    src = _run(tmp_path, "src")
    evaluate([str(src), "--checkpoints", "--episodes", "2", "--no-progress"])
    out = src / "eval-checkpoints"
    rows = json.loads((out / "curve.json").read_text())["curve"]
    # the final policy is the last kept checkpoint's (80 env steps), so it is not a point of its own
    assert [(r["point"], r["env_steps"]) for r in rows] == [("step-000000040", 40), ("step-000000080", 80)]
    assert (out / "curve.csv").read_text().splitlines()[0].startswith("env_steps,point,finished,D_dB,D_dB_ci95")
    from marl_vaa.config import EnvConfig

    cfg = EnvConfig.from_dict(resolve_policy(str(src)).meta["env"])
    alone = evaluate_policy(resolve_policy(str(src / "checkpoints" / "step-000000040.pt")), cfg, episodes=2,
                            keep_steps=False)["summary"]
    assert rows[0]["D_dB"] == pytest.approx(alone["D_dB"], abs=1e-9) and rows[0]["M_dB"] == alone["M_dB"]
    # a rerun reads every point back (nothing is evaluated again)
    monkeypatch.setattr(curve, "evaluate_policy", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    monkeypatch.setattr(curve, "reference_trace", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    evaluate([str(src), "--checkpoints", "--episodes", "2", "--no-progress"])
    assert json.loads((out / "curve.json").read_text())["curve"] == rows
    # another episode count is refused where an evaluation already is, before anything runs
    msg = refuse(evaluate, [str(src), "--checkpoints", "--episodes", "3", "--no-progress"])
    assert "already holds an evaluation of" in msg and "--overwrite" in msg
    plain = _run(tmp_path, "plain", checkpoint_keep_every=None)
    msg = refuse(evaluate, [str(plain), "--checkpoints", "--no-progress"])
    assert "the run keeps no checkpoints" in msg and "checkpoint_keep_every" in msg
    msg = refuse(evaluate, [str(tmp_path), "--checkpoints", "--out", str(tmp_path / "o"), "--no-progress"])
    assert "not a run directory (no config.yaml)" in msg
    # without the refined M search the points are evaluated again, with the same D, M and reward
    monkeypatch.undo()
    evaluate([str(src), "--checkpoints", "--episodes", "2", "--refined-episodes", "0", "--no-progress"])
    again = json.loads((out / "curve.json").read_text())["curve"]
    assert [(r["D_dB"], r["M_dB"], r["reward"]) for r in again] == [(r["D_dB"], r["M_dB"], r["reward"]) for r in rows]
    assert json.loads((out / "step-000000040" / "summary.json").read_text())["summary"]["refined_episodes"] == 0


def test_heldout_curves_script_tables_the_seeds_of_one_recipe(tmp_path, capsys):
    from train import heldout_curves

    runs = [_run(tmp_path, f"s{s}", seed=s) for s in (0, 1)]
    md = tmp_path / "curve.md"
    heldout_curves.main([str(r) for r in runs] + ["--episodes", "2", "--refined-episodes", "0", "--no-progress",
                                                  "--markdown", str(md)])
    lines = md.read_text().splitlines()
    rows = [ln for ln in lines if ln.startswith("| 40 ") or ln.startswith("| 80 ")]
    assert len(rows) == 2 and all(" ± " in r for r in rows)  # two seeds: a mean and an interval per point
    import json

    d0 = json.loads((runs[0] / "eval-checkpoints" / "curve.json").read_text())["curve"][0]["D_dB"]
    assert f"{d0:.2f} / " in rows[0]  # each run's D, in the order given
    assert "python train/heldout_curves.py" in md.read_text()
    points = json.loads(md.with_suffix(".json").read_text())["runs"]  # each run's points, for ablation_summary --pair
    assert list(points) == ["s0", "s1"] and points["s0"][0]["D_dB"] == d0 and points["s0"][0]["env_steps"] == 40


def test_a_curve_point_is_evaluated_again_when_its_checkpoint_is_newer(tmp_path):
    import json
    import os

    from marl_vaa.config import EnvConfig
    from marl_vaa.evaluate import evaluate_curve, resolve_policy

    src = _run(tmp_path, "src")
    cfg = EnvConfig.from_dict(resolve_policy(str(src)).meta["env"])
    logs = []
    evaluate_curve(src, cfg, tmp_path / "c", episodes=2, refined_episodes=0, log=logs.append)
    ck = src / "checkpoints" / "step-000000040.pt"
    later = (tmp_path / "c" / "step-000000040" / "summary.json").stat().st_mtime + 10
    os.utime(ck, (later, later))  # as if the run had been trained again after the curve
    logs.clear()
    evaluate_curve(src, cfg, tmp_path / "c", episodes=2, refined_episodes=0, log=logs.append)
    assert "(read back)" not in logs[0] and "(read back)" in logs[1]
    assert json.loads((tmp_path / "c" / "curve.json").read_text())["curve"][0]["env_steps"] == 40
