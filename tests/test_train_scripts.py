"""The scripts of the top-level train/ folder, imported as modules: training entry points and reports."""

import json
import math

import pytest
import torch
import yaml

from train import experiment_runs, recurrent_ppo, sb3_baselines, training_report

torch.set_num_threads(1)

TINY = ["--set", "train.num_envs=2", "--set", "train.rollout_steps=10", "--set", "train.bptt_chunk=5",
        "--set", "train.epochs=1", "--set", "train.total_env_steps=40", "--set", "env.max_cycles=10",
        "--set", "env.sampler_params={n_points: 256, antipodal: true}", "--set", "torch_threads=1"]


def test_recurrent_ppo_trains_one_run(tmp_path, capsys):
    policy = recurrent_ppo.main(["--algo", "ppo_la", "--preset", "paper-8", "--seed", "3", "--run-dir",
                                 str(tmp_path / "run"), "--no-progress"] + TINY)
    assert policy.is_file() and "policy written to" in capsys.readouterr().out
    saved = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert saved["algo"] == "ppo_la" and saved["seed"] == 3 and saved["train"]["total_env_steps"] == 40


def test_training_scripts_refuse_other_families_and_bad_configs(tmp_path, capsys):
    with pytest.raises(SystemExit):
        sb3_baselines.main(["--algo", "mappo"])
    assert "invalid choice: 'mappo'" in capsys.readouterr().err
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"algo": "mappo", "env": {"preset": "paper-8"}}))
    with pytest.raises(SystemExit, match="trains mappo, not --algo ppo_la"):
        recurrent_ppo.main(["--algo", "ppo_la", "--config", str(cfg)])
    with pytest.raises(SystemExit, match=r"python -m train.recurrent_ppo: .*unknown"):
        recurrent_ppo.main(["--algo", "mappo", "--set", "trian.lr=1"])


def test_experiment_runs_trains_then_reuses(tmp_path, capsys):
    exp = {"name": "tiny", "algos": ["mappo"], "fixed_policies": ["static"], "presets": ["paper-8"], "seeds": [0],
           "torch_threads": 1,
           "train_env": {"max_cycles": 10, "sampler_params": {"n_points": 256, "antipodal": True}},
           "train_budget": {"mappo": {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 1,
                                      "total_env_steps": 40}},
           "eval": {"episodes": 2, "winds": ["dryden"], "speeds": [5.0]}, "paper_values": {"swarms": 0}}
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(exp))
    out = experiment_runs.main(["--config", str(cfg), "--out", str(tmp_path / "out"), "--no-progress"])
    assert (out / "runs" / "mappo-paper-8-s0" / "policy.pt").is_file() and not (out / "cells").exists()
    capsys.readouterr()
    experiment_runs.main(["--config", str(cfg), "--out", str(out), "--no-progress"])
    assert "finished run reused" in capsys.readouterr().out


def test_fixed_policies_help_describes_every_option_with_its_default(capsys):
    import re

    from train import fixed_policies

    with pytest.raises(SystemExit):
        fixed_policies.main(["--help"])
    opts = capsys.readouterr().out.split("options:\n", 1)[1]
    entries = [e for e in re.split(r"\n(?=  -)", opts) if not e.strip().startswith("-h, --help")]
    assert len(entries) >= 9 and all("default" in e for e in entries), entries


def test_observation_ranges_prints_each_setting(tmp_path, capsys):
    from train import observation_ranges
    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--seed", "0", "--run-dir",
                        str(tmp_path / "run"), "--no-progress"] + TINY)
    capsys.readouterr()
    observation_ranges.main([str(tmp_path / "run"), "--episodes", "2", "--motions", "hold,drift"])
    out = capsys.readouterr().out
    assert "| training env (dryden, hold) |" in out and "| dryden 6 m/s, drift |" in out
    drift = next(line for line in out.splitlines() if line.startswith("| dryden 6 m/s, drift"))
    hold = next(line for line in out.splitlines() if line.startswith("| dryden 6 m/s, hold"))
    header = next(line for line in out.splitlines() if line.startswith("| setting")).split("|")
    dx, zero = header.index(" dx p99 "), header.index(" weights at 0 ")
    assert float(drift.split("|")[dx]) > 10 * float(hold.split("|")[dx])   # the swarm drifts away
    assert all(0.0 <= float(line.split("|")[zero]) <= 1.0 for line in (drift, hold))
    with pytest.raises(SystemExit, match="observation_ranges: .*policy.pt"):
        observation_ranges.main([str(tmp_path)])
    with pytest.raises(SystemExit, match="observation_ranges: .*motion"):
        observation_ranges.main([str(tmp_path / "run"), "--motions", "teleport"])
    with pytest.raises(SystemExit):
        observation_ranges.main([str(tmp_path / "run"), "--episodes", "0"])
    assert "must be an integer >= 1" in capsys.readouterr().err


def test_a_policy_is_not_evaluated_in_another_input_frame(tmp_path, capsys):
    from marl_vaa.config import load_env_config
    from marl_vaa.evaluate import evaluate_policy, resolve_policy
    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "run"), "--no-progress",
                        "--set", "env.displacement_frame=swarm"] + TINY)
    policy = resolve_policy(str(tmp_path / "run"))
    cfg = load_env_config("paper-8", max_cycles=2, sampler_params={"n_points": 256, "antipodal": True})
    with pytest.raises(ValueError, match="reads displacement_frame swarm, the scenario has start"):
        evaluate_policy(policy, cfg, episodes=1, refined_episodes=0)
    s = evaluate_policy(policy, cfg.replace(displacement_frame="swarm"), episodes=1, refined_episodes=0)["summary"]
    assert math.isfinite(s["D_dB"])
    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "shared"),
                        "--no-progress", "--set", "env.shared=phasor", "--set", "env.phase_frame=shared"] + TINY)
    policy = resolve_policy(str(tmp_path / "shared"))
    cfg = cfg.replace(shared="phasor")
    with pytest.raises(ValueError, match="reads phase_frame shared, the scenario has centre: .*--set phase_frame=shared"):
        evaluate_policy(policy, cfg, episodes=1, refined_episodes=0)
    s = evaluate_policy(policy, cfg.replace(phase_frame="shared"), episodes=1, refined_episodes=0)["summary"]
    assert math.isfinite(s["D_dB"])


def test_curve_marks_averages_the_updates_up_to_each_mark(tmp_path, capsys):
    from train import curve_marks
    run = tmp_path / "run-s0"
    run.mkdir()
    lines = ["update,env_steps,D_dB"] + [f"{i},{1000 * i},{float(i)}" for i in range(1, 21)]
    (run / "progress.csv").write_text("\n".join(lines) + "\n")
    assert curve_marks.main([str(run), "--marks", "5000,10500,30000", "--window", "3"]) == 0
    assert capsys.readouterr().out.split() == ["run-s0", "20000", "4.00", "/", "9.00", "/", "-"]  # (3+4+5)/3, (8+9+10)/3
    assert curve_marks.main([str(run), "--marks", "5k"]) == 2
    assert "--marks must be comma-separated integers" in capsys.readouterr().err
    assert curve_marks.main([str(run), "--marks", "5000", "--key", "X"]) == 2
    assert "no column 'X'" in capsys.readouterr().err


def test_ablation_summary_pairs_each_row_with_the_reference_by_seed(tmp_path, capsys):
    from train import ablation_summary

    def results(folder, fname, variant, d, refs=None):
        (tmp_path / folder).mkdir(exist_ok=True)
        (tmp_path / folder / fname).write_text(json.dumps({
            "variants": {variant: {"seeds": {str(s): {"D_dB": v} for s, v in enumerate(d)}}},
            "references": {n: {"D_dB": x} for n, x in (refs or {}).items()}}))

    refs = {n: float(i) for i, n in enumerate(ablation_summary.REFERENCES)}
    results("base", "r.json", "a", [1.0, 2.0, 3.0], refs)
    results("other", "r.json", "b", [1.5, 2.0, 3.7])
    rows = [("base", "the reference", {"p8": ("base", "r.json", "a")}),
            ("b", "a change", {"p8": ("other", "r.json", "b"), "p16": ("missing", "r.json", "b")})]
    text = ablation_summary.summary(tmp_path, rows, presets=("p8", "p16"))
    line = next(x for x in text.splitlines() if x.startswith("| b |"))
    assert "(+0.50 / +0.00 / +0.70)" in line and line.endswith("| - | - |")
    assert "p8: phase_rule 0.00, kalman_rule 1.00" in text
    with pytest.raises(SystemExit):
        ablation_summary.main(["--root", str(tmp_path / "nowhere")])
    assert "no such folder" in capsys.readouterr().err


def test_ablation_summary_pair_gives_b_minus_a_by_seed_and_names_a_bad_spec(tmp_path, capsys):
    from train import ablation_summary

    def results(folder, variant, seeds):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "results.json").write_text(json.dumps({"variants": {variant: {"seeds": {
            str(s): {k: v + i for i, k in enumerate(ablation_summary.PAIR_KEYS)} for s, v in seeds.items()}}}}))

    results("a", "x", {0: 1.0, 1: 2.0, 2: 3.0})
    results("b", "y", {1: 2.5, 2: 2.0, 3: 9.0})  # seeds 1 and 2 in common
    text = ablation_summary.paired(tmp_path, "a:x", "b/results.json:y")
    line = next(x for x in text.splitlines() if x.startswith("| D_dB |"))
    assert "+0.500 / -1.000" in line and line.endswith("| -0.250 ± 9.529 |") and text.endswith("seeds: 1, 2")
    assert len([x for x in text.splitlines() if x.startswith("| ")]) == 1 + len(ablation_summary.PAIR_KEYS)
    for spec, why in (("a", "expected FOLDER"), ("a:z", "no variant 'z'"), ("c:x", "no results file")):
        with pytest.raises(SystemExit):
            ablation_summary.main(["--root", str(tmp_path), "--pair", spec, "b:y"])
        assert why in capsys.readouterr().err


def test_ablation_summary_pairs_a_held_out_curve_point_by_seed(tmp_path, capsys):
    from train import ablation_summary

    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "results.json").write_text(json.dumps({"variants": {"x": {"seeds": {
        str(s): {k: 1.0 for k in ablation_summary.PAIR_KEYS} for s in (0, 1)}}}}))
    (tmp_path / "c").mkdir()
    point = lambda steps, v: {"env_steps": steps, **{k: v for k in ablation_summary.PAIR_KEYS}}  # noqa: E731
    (tmp_path / "c" / "heldout_curve.json").write_text(json.dumps({"runs": {
        "mappo-realistic-8-s0": [point(100, 0.0), point(200, 1.5)], "mappo-realistic-8-s1": [point(200, 3.0)]}}))
    text = ablation_summary.paired(tmp_path, "a:x", "c/heldout_curve.json@200")
    line = next(x for x in text.splitlines() if x.startswith("| D_dB |"))
    assert "+0.500 / +2.000" in line and text.endswith("seeds: 0, 1")
    for spec, why in (("c/heldout_curve.json@150", "'mappo-realistic-8-s0' has no point there (its points: 100, 200)"),
                      ("c/heldout_curve.json@x", "with an integer"), ("d/heldout_curve.json@200", "no curve file")):
        with pytest.raises(SystemExit):
            ablation_summary.main(["--root", str(tmp_path), "--pair", "a:x", spec])
        assert why in capsys.readouterr().err


def test_compare_extend_continues_finished_runs_as_if_trained_with_the_larger_budget(tmp_path):
    from marl_vaa.experiments import load_experiment
    from marl_vaa.experiments.runner import Runner
    from marl_vaa.experiments.runs import run_meta

    def exp(steps):
        return load_experiment(data={
            "name": "tiny", "algos": ["mappo"], "fixed_policies": ["static"], "presets": ["paper-8"], "seeds": [0],
            "torch_threads": 1, "train_env": {"max_cycles": 10, "sampler_params": {"n_points": 256, "antipodal": True}},
            "train_budget": {"mappo": {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 1,
                                       "total_env_steps": steps}},
            "eval": {"episodes": 2, "winds": ["dryden"], "speeds": [5.0]}, "paper_values": {"swarms": 0}})

    logs = []
    run = "runs/mappo-paper-8-s0"
    Runner(exp(40), tmp_path / "ext", log=logs.append).train_all()
    with pytest.raises(ValueError, match="differs in train.total_env_steps.*--extend"):
        Runner(exp(80), tmp_path / "ext", log=logs.append).train_all()
    with pytest.raises(ValueError, match="not smaller"):
        Runner(exp(20), tmp_path / "ext", log=logs.append, extend=True).train_all()
    Runner(exp(80), tmp_path / "ext", log=logs.append, extend=True).train_all()
    assert any("extending from 40 to 80 env steps" in line for line in logs)
    Runner(exp(80), tmp_path / "fresh", log=logs.append).train_all()
    assert run_meta(tmp_path / "ext" / run)["env_steps"] == 80
    a, b = (torch.load(o / run / "policy.pt", weights_only=False) for o in (tmp_path / "ext", tmp_path / "fresh"))
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in b["state_dict"])
    logs.clear()
    Runner(exp(80), tmp_path / "ext", log=logs.append, extend=True).train_all()  # nothing left to extend
    assert any("finished run reused" in line for line in logs)


def test_predictor_rule_acts_on_the_predictors_real_part_and_refuses_a_policy_without_one(tmp_path, capsys):
    from marl_vaa.config import load_env_config
    from marl_vaa.evaluate import resolve_policy
    from train import predictor_rule

    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "pred"), "--no-progress",
                        "--set", "train.aux_phasor=0.5", "--set", "train.aux_phasor_net=predictor"] + TINY)
    policy = resolve_policy(str(tmp_path / "pred"))
    rule = predictor_rule.PredictionRule(policy)
    cfg = load_env_config("paper-8", max_cycles=3, sampler_params={"n_points": 256, "antipodal": True})
    import marl_vaa
    env = marl_vaa.SwarmVectorEnv(cfg, num_envs=2, seed=5)
    obs, state, _ = env.reset(seed=5)
    net, hc = policy.net, policy.net.actor.initial_state(2 * 8, "cpu")
    for t in range(3):  # max(0, Re) of the prediction, clipped to 1, with the predictor's state carried
        starts = torch.full((2,), float(t == 0))
        w = rule.act(obs, state, env.core, starts)
        x = net.actor_input(obs.float(), state.float()).reshape(1, 16, -1)
        with torch.no_grad():
            _, hc, pred = net.actor.trunk_and_prediction(x, hc, starts.repeat_interleave(8).view(1, -1))
        assert torch.equal(w, pred[0, :, 0].clamp(0, 1).view(2, 8))
        obs, state, *_ = env.step(w)
    predictor_rule.main([str(tmp_path / "pred"), "--episodes", "1"])
    row = capsys.readouterr().out.strip().splitlines()[-1].split("|")
    assert row[1].strip() == "pred" and all(math.isfinite(float(c)) for c in row[2:8])
    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "head"), "--no-progress",
                        "--set", "train.aux_phasor=0.5"] + TINY)
    with pytest.raises(SystemExit, match="head: the policy has no separate predictor .*allowed: policies trained with "
                                         "train.aux_phasor_net: predictor"):
        predictor_rule.main([str(tmp_path / "head"), "--episodes", "1"])


def test_all_off_steps_counts_the_steps_a_rule_switches_everyone_off_and_scores_it_floored(tmp_path, capsys):
    """D is scale-invariant: weights of 1e-5 give the D of weights of 1, while exact zeros are floored at -30 dB; the
    wrapper counts the steps at which every weight is 0 and raises the weights to the floor; bad input is one line."""
    import marl_vaa
    from marl_vaa.config import load_env_config
    from marl_vaa.physics.beam import D_FLOOR
    from train import all_off_steps

    cfg = load_env_config("paper-8", max_cycles=3, sampler_params={"n_points": 256, "antipodal": True})
    env = marl_vaa.SwarmVectorEnv(cfg, num_envs=2, seed=5)
    env.reset(seed=5)
    ones = torch.ones(2, 8, dtype=env.core.dtype)
    d1, dt, d0 = (env.core.instant_beam(w).D_lin for w in (ones, 1e-5 * ones, 0 * ones))
    assert torch.allclose(d1, dt, rtol=1e-4) and torch.all(d0 <= D_FLOOR)

    class Off:  # every UAV off at the first step of each episode, all on after it
        name = "off"

        def act(self, obs, state, core, starts):
            return torch.ones(obs.shape[0], 8) * (1 - starts.unsqueeze(-1))

    wrapped = all_off_steps.Floored(Off(), 1e-5)
    obs, state, _ = env.reset(seed=5)
    for t in range(3):
        w = wrapped.act(obs, state, env.core, torch.full((2,), float(t == 0)))
        obs, state, *_ = env.step(w)
    assert (wrapped.all_off, wrapped.steps) == (2, 6) and float(w.min()) == 1.0
    assert float(all_off_steps.Floored(Off(), 1e-5).act(obs, state, env.core, torch.ones(2)).max()) == pytest.approx(1e-5)

    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "run"), "--no-progress"]
                       + TINY)
    all_off_steps.main(["--scenario", str(tmp_path / "run"), "--policies", "phase_rule," + str(tmp_path / "run"),
                        "--episodes", "1"])
    rows = capsys.readouterr().out.strip().splitlines()[-2:]
    for row, name in zip(rows, ("phase_rule", str(tmp_path / "run"))):
        cells = row.split("|")
        assert len(cells) == 10 and cells[1].strip() == name and all(math.isfinite(float(c)) for c in cells[2:9])
    with pytest.raises(SystemExit, match="--floor must be in \\(0, 0.01\\)"):
        all_off_steps.main(["--scenario", str(tmp_path / "run"), "--policies", "phase_rule", "--floor", "0.5"])
    with pytest.raises(SystemExit, match="a folder without config.yaml"):
        all_off_steps.main(["--scenario", str(tmp_path), "--policies", "phase_rule"])


def test_sampled_policy_scores_the_mean_and_the_samples_and_sharpens_a_centred_actor(tmp_path, capsys):
    """One row per concentration factor: the same mean columns, the samples' Beta std about 1/sqrt(c) as wide, the
    same numbers for the same seed; --concentration without the prior is refused in one line."""
    from train import sampled_policy

    prior = ["--set", "train.aux_phasor=0.5", "--set", "train.aux_phasor_net=predictor",
             "--set", "train.actor_prior=prediction", "--set", "train.action_margin=0.1"]
    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "prior"),
                        "--no-progress"] + prior + TINY)
    args = [str(tmp_path / "prior"), "--episodes", "1", "--concentration", "16"]
    sampled_policy.main(args)
    rows = [r.split("|") for r in capsys.readouterr().out.strip().splitlines()[-2:]]
    assert [float(r[2]) for r in rows] == [1.0, 16.0]
    assert rows[0][3:6] == rows[1][3:6] and all(math.isfinite(float(c)) for r in rows for c in r[3:10])
    assert rows[0][6] != rows[0][3]  # the samples are not the mean
    assert 0.15 < float(rows[1][9]) / float(rows[0][9]) < 0.4  # about 1/4
    sampled_policy.main(args)
    assert [r.split("|") for r in capsys.readouterr().out.strip().splitlines()[-2:]] == rows  # seeded samples
    recurrent_ppo.main(["--algo", "mappo", "--preset", "paper-8", "--run-dir", str(tmp_path / "plain"),
                        "--no-progress"] + TINY)
    with pytest.raises(SystemExit, match="plain: --concentration applies to an actor centred on its predictor"):
        sampled_policy.main([str(tmp_path / "plain"), "--concentration", "4"])
    with pytest.raises(SystemExit, match="no such file or folder"):
        sampled_policy.main([str(tmp_path / "missing")])
