"""``marl-vaa compare`` beyond the first release: evaluation motions, policy variants, the consensus
sweep (the decentralisation trade-off), noise and delay sweeps; old configs keep their cache keys."""

import hashlib
import json
import re
import shutil
import warnings
from pathlib import Path

import pytest
import torch
import yaml

from marl_vaa import compare
from marl_vaa.experiments import CellCache, Runner, RunSpec, Scenario, load_experiment
from marl_vaa.experiments.cells import digest, env_key
from marl_vaa.experiments.plan import consensus_cells, cross_size_cells, preset_cells
from marl_vaa.experiments.spec import PHASOR_POLICIES
from marl_vaa.experiments.store import resumable_files
from conftest import no_eval, no_train, with_overrides

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parent.parent

TINY_TRAIN = {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "epochs": 1, "total_env_steps": 40,
              "max_wall_time_s": 120, "oracle_every": 5}
SWEEPS = {
    "name": "sweeps",
    "algos": [],
    "variants": {"mappo_phasor": {"algo": "mappo", "env": {"shared": "phasor"}, "train": TINY_TRAIN}},
    "fixed_policies": ["static", "phase_rule", "consensus_rule", "oracle"],
    "presets": ["paper-8"],
    "seeds": [0],
    "torch_threads": 1,
    "train_env": {"motion": "hold", "reward": "db", "max_cycles": 6,
                  "sampler_params": {"n_points": 256, "antipodal": True},
                  "wind": "random", "wind_params": {"types": ["constant", "dryden"], "speed_range": [2.0, 8.0]}},
    "eval": {"episodes": 2, "winds": ["dryden"], "speeds": [5.0], "refined_episodes": 0, "motions": ["hold", "drift"]},
    "generalisation": {"noise": {"obs_delay_steps": [0, 1], "position_bias_sigma": [0.0, 0.01]},
                       "noise_policies": ["mappo_phasor", "phase_rule"],
                       "consensus": {"rounds": [1, "exact"], "comm_range": [40.0],
                                     "policies": ["mappo_phasor", "consensus_rule"]}},
    "paper_values": {"swarms": 0},
}


def _data(**over):
    return with_overrides(SWEEPS, **over)


def _exp(**over):
    return load_experiment(data=_data(**over))


@pytest.mark.parametrize("key,value,match", [
    ("eval.motions", ["hover"], r"unknown eval.motions \['hover'\]; allowed: drift, hold"),
    ("eval.motions", [], r"eval.motions must not be empty"),
    ("eval.motions", ["hold", "mixed"], r"unknown eval.motions \['mixed'\]; allowed: drift, hold$"),
    ("train_env.motion", "mixed", r"the evaluation motion of paper-8 .* is 'mixed', a training motion; set eval.env.motion"),
    ("eval.motion_params", {"drift": 3}, r"eval.motion_params.drift must be a mapping"),
    ("eval.motion_params", {"drift": {"speed": 1.0}}, r"evaluation scenario paper-8_dryden_v5_drift of .*motion_params"),
    ("generalisation.motion", "drift", None),
    ("variants.mappo", {"algo": "mappo"}, r"variants.mappo: 'mappo' is an algorithm or fixed-policy name"),
    ("variants.a-b", {"algo": "mappo"}, r"variants.a-b: a variant name must be letters"),
    ("variants.v", {"algo": "a2c"}, r"unknown variants.v.algo 'a2c'; allowed: mappo, ppo_la"),
    ("variants.v", {"train": {}}, r"variants.v needs algo \(one of mappo, .*\) or config"),
    ("variants.v", {"config": "nope"}, r"variants.v: no base training config .*nope-paper-8.yaml"),
    ("variants.v", {"algo": "mappo", "colour": 1}, r"unknown variants.v key\(s\) \['colour'\]; allowed: algo, config"),
    ("variants.v", {"algo": "mappo", "env": {"windd": 1}}, r"unknown variants.v.env key\(s\) \['windd'\]"),
    ("variants.v", {"algo": "mappo", "seeds": [0, 0]}, r"variants.v.seeds has duplicates"),
    ("variants.v", {"algo": "mappo", "seeds": {"paper-16": [0]}}, r"unknown variants.v.seeds key\(s\) \['paper-16'\]"),
    ("variants.v", {"algo": "mappo", "presets": ["paper-32"]}, r"unknown variants.v.presets \['paper-32'\]"),
    ("variants.v", {"algo": "ppo_la", "config": "ppo_la_nope"}, r"no base training config .*ppo_la_nope-paper-8.yaml"),
    ("variants.v", {"algo": "mappo", "config": "ppo_la_shared"}, r"ppo_la_shared-paper-8.yaml: algo is 'ppo_la', expected 'mappo'"),
    ("variants.v", {"algo": "mappo", "train": {"learning_rate": 1}}, r"training config for v-paper-8-s0 \(variants.v\): .*learning_rate"),
    ("variants.v", {"algo": "ppo", "config": {"paper-16": "ppo-paper-16"}}, r"unknown variants.v.config key\(s\) \['paper-16'\]"),
    ("fixed_presets", {"gradient_oracle": ["paper-8"]}, r"unknown fixed_presets key\(s\) \['gradient_oracle'\]; allowed: static"),
    ("fixed_presets", {"oracle": ["paper-32"]}, r"unknown fixed_presets.oracle \['paper-32'\]; allowed: paper-8"),
    ("generalisation.noise", {"obs_delay_steps": [0.5]}, r"generalisation.noise.obs_delay_steps must hold integers >= 0"),
    ("generalisation.noise", {"position_bias_sigma": [-1.0]}, r"generalisation.noise.position_bias_sigma must hold finite numbers >= 0"),
    ("generalisation.noise", {"gps": [1.0]}, r"unknown generalisation.noise key\(s\) \['gps'\]; allowed: position_noise, wind_speed_noise, position_bias_sigma"),
    ("generalisation.noise_policies", ["ppo"], r"unknown generalisation.noise_policies \['ppo'\]"),
    ("generalisation.consensus.rounds", [1, "all"], r"generalisation.consensus.rounds must hold integers >= 0 or 'exact'"),
    ("generalisation.consensus.rounds", [-1], r"generalisation.consensus.rounds must hold integers >= 0"),
    ("generalisation.consensus.comm_range", [0.0], r"generalisation.consensus.comm_range must hold numbers > 0"),
    ("generalisation.consensus.comm_range", None, r"generalisation.consensus needs comm_range"),
    ("generalisation.consensus.policies", ["phase_rule"], r"consensus.policies: phase_rule is evaluated with shared: centroid"),
    ("generalisation.consensus.policies", ["mappo"], r"unknown generalisation.consensus.policies \['mappo'\]"),
    ("generalisation.consensus.references", ["gradient_oracle"], r"unknown generalisation.consensus.references"),
    ("generalisation.consensus.bandwidth", 3, r"unknown generalisation.consensus key\(s\) \['bandwidth'\]"),
    ("generalisation.cross_size", [["paper-8"]], r"unknown generalisation.cross_size\[\] \['paper-8'\]|at least two presets"),
    ("generalisation.cross_size", "yes", r"generalisation.cross_size must be true, false or a list of preset groups"),
    ("generalisation.cross_wind", {"winds": ["dryden"], "policy": "ppo"}, r"generalisation.cross_wind needs ppo in algos or variants"),
])
def test_new_keys_are_validated_with_one_clear_line(key, value, match):
    if match is None:  # a good value
        exp = _exp(**{key: value})
        assert exp.ref_motion == "drift" and exp.ref_scenario("paper-8").motion == "drift"
        return
    with pytest.raises(ValueError, match=match) as e:
        _exp(**{key: value})
    assert "\n" not in str(e.value)


def test_plan_expands_motions_variants_per_preset_seeds_and_the_sweeps():
    d = _data(presets=["paper-8", "paper-16"], algos=["mappo"], seeds=[0, 1])
    d["variants"]["ppo_la_shared"] = {"config": "ppo_la_shared", "train": TINY_TRAIN,  # algo from the file
                                      "seeds": {"paper-8": [3, 4, 5]}}
    d["variants"]["sb3_ppo"] = {"algo": "ppo", "config": {"paper-8": "ppo-paper-16", "paper-16": "ppo-paper-16"},
                                "presets": ["paper-16"], "seeds": [7]}
    d["generalisation"]["cross_size"] = True
    d["fixed_presets"] = {"oracle": ["paper-16"]}
    exp = load_experiment(data=d)
    labels = [r.label for r in exp.runs()]
    assert labels == ["mappo-paper-8-s0", "mappo-paper-8-s1", "mappo_phasor-paper-8-s0", "mappo_phasor-paper-8-s1",
                      "ppo_la_shared-paper-8-s3", "ppo_la_shared-paper-8-s4", "ppo_la_shared-paper-8-s5",
                      "mappo-paper-16-s0", "mappo-paper-16-s1", "mappo_phasor-paper-16-s0", "mappo_phasor-paper-16-s1",
                      "sb3_ppo-paper-16-s7"]
    tc = exp.train_config(RunSpec("ppo_la", "paper-8", 3, variant="ppo_la_shared"), Path("/tmp/x"))
    assert tc.algo == "ppo_la" and tc.train["actor"] == "shared" and tc.train["total_env_steps"] == 40
    assert tc.run_dir == "/tmp/x/runs/ppo_la_shared-paper-8-s3"
    assert exp.train_config(RunSpec("mappo", "paper-16", 0, variant="mappo_phasor"), Path("o")).env["shared"] == "phasor"
    assert exp.train_config(RunSpec("ppo", "paper-16", 7, variant="sb3_ppo"), Path("o")).env["preset"] == "paper-16"
    # every main-grid cell exists per motion; the base motion keeps the first release's scenario (and label)
    grid = exp.grid("paper-8")
    assert grid == [Scenario("paper-8", "dryden", 5.0), Scenario("paper-8", "dryden", 5.0, motion="drift")]
    assert [s.label for s in grid] == ["paper-8_dryden_v5", "paper-8_dryden_v5_drift"]
    cells = preset_cells(exp, "paper-8")
    assert len(cells) == len(set(cells))
    main = [c for c in cells if c[1] in grid]
    assert len(main) == 2 * (2 + 2 + 3 + 3)  # motions x (mappo, mappo_phasor, ppo_la_shared seeds, fixed but oracle)
    assert "oracle" not in [c[0] for c in cells] and "oracle" in [c[0] for c in preset_cells(exp, "paper-16")]
    assert not [c for c in preset_cells(exp, "paper-16") if isinstance(c[0], RunSpec) and c[0].name == "ppo_la_shared"]
    # the phasor rule and the phasor variant read the shared phasor; the others keep the plain scenario
    sc = grid[0]
    assert exp.eval_env_config(sc, "consensus_rule").shared == "phasor"
    assert exp.eval_env_config(sc, "mappo_phasor").shared == "phasor"
    assert exp.eval_env_config(sc, "phase_rule").shared == "centroid" == exp.eval_env_config(sc, "mappo").shared
    assert exp.eval_env_config(grid[1]).motion == "drift"
    # consensus: each (range, rounds) for each policy instance; exact is the plain reference scenario
    cons = consensus_cells(exp, "paper-8")
    assert len(cons) == (2 + 1) * 2
    rounds = dict(exp.consensus_scenarios("paper-8", 40.0))
    assert rounds["exact"] == exp.ref_scenario("paper-8") and rounds[1].label == "paper-8_dryden_v5_range40_cr1"
    cfg = exp.eval_env_config(rounds[1], "consensus_rule")
    assert (cfg.consensus_rounds, cfg.comm_range, cfg.shared) == (1, 40.0, "phasor")
    # the delay and bias sweeps: one key at a time from the scenario's own value
    noise = exp.noise_scenarios("paper-8")
    assert [s.label for s in noise] == ["paper-8_dryden_v5", "paper-8_dryden_v5_delay1", "paper-8_dryden_v5_pb0.01"]
    assert exp.eval_env_config(noise[1]).obs_delay_steps == 1 and exp.eval_env_config(noise[2]).position_bias_sigma == 0.01
    # cross-size: every learned policy of algo mappo, seeds of the training preset
    cs = cross_size_cells(exp)
    assert {c[0].name for c in cs} == {"mappo", "mappo_phasor"} and len(cs) == 2 * 2 * 2 * 2
    text = compare.plan_text(exp)
    assert "12 training runs" in text and "(hold, drift;" in text and "sb3_ppo-paper-16-s7" in text


def test_noise_sweep_starts_from_the_presets_own_value():
    """The realistic presets have 1 cm position noise: 0.01 is their plain scenario, 0.0 a new one."""
    exp = _exp(presets=["realistic-8"], **{"generalisation.noise": {"position_noise": [0.0, 0.01]},
                                          "generalisation.consensus": None, "eval.motions": None})
    assert [s.label for s in exp.noise_scenarios("realistic-8")] == ["realistic-8_dryden_v5", "realistic-8_dryden_v5_pn0"]
    assert exp.eval_env_config(exp.noise_scenarios("realistic-8")[1]).position_noise == 0.0


def test_phasor_policies_are_the_fixed_policies_that_read_the_shared_phasor():
    from marl_vaa.algos.policies import POLICY_NAMES
    from marl_vaa.config import load_env_config
    from marl_vaa.evaluate import evaluate_policy, resolve_policy

    cfg = load_env_config("paper-8", wind="dryden", max_cycles=2, sampler_params={"n_points": 64, "antipodal": True})
    readers = set()
    for name in POLICY_NAMES:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            evaluate_policy(resolve_policy(name), cfg, episodes=1, refined_steps=[], keep_steps=False)
        if any("shared mean phasor" in str(x.message) for x in w):
            readers.add(name)
    assert readers == set(PHASOR_POLICIES)


def capsys_lines(capsys, argv) -> list[str]:
    capsys.readouterr()
    compare.main(argv)
    return capsys.readouterr().out.split()


def test_tiny_comparison_with_motions_a_variant_and_the_sweeps_end_to_end_then_resumes(tmp_path, capsys):
    cfg_path = tmp_path / "sweeps.yaml"
    cfg_path.write_text(yaml.safe_dump(SWEEPS))
    out = tmp_path / "out"
    compare.main(["--config", str(cfg_path), "--out", str(out), "--no-progress"])
    text = (out / "report.md").read_text()
    for heading in ("## paper-8, motion hold", "## paper-8, motion drift", "### Noise robustness",
                    "| policy | obs_delay_steps 0 steps (the preset's own) | obs_delay_steps 1 steps |",
                    "| policy | position_bias_sigma 0 m (the preset's own) | position_bias_sigma 0.01 m |",
                    "### The decentralisation trade-off: D against consensus rounds",
                    "| policy | range (m) | D, 1 rounds | D, exact |", "| oracle (reference) | - |",
                    "| mappo_phasor-paper-8-s0 | 40 |", "consensus_rule evaluated with shared: phasor",
                    # navigation: the contents link every preset x motion section, whose anchors exist
                    "## Contents", "| paper | 8 | [paper-8, motion hold](#paper-8-hold) | [paper-8, motion drift](#paper-8-drift) |",
                    '<a id="paper-8-drift"></a>', '<a id="consensus-rounds"></a>', "## Policies compared",
                    "| mappo_phasor | decentralised, learned | MAPPO; base config mappo-<preset>; env {\"shared\": \"phasor\"}",
                    "| consensus_rule | decentralised rule |", "| oracle | reference (knows the true state) |",
                    "## Training budgets (which learners are undertrained)",
                    "| mappo_phasor | 40 of 2000000 (2e-05); 1 seed; ", "## Decentralised vs centralised, per setting",
                    "### paper: D (dB, higher better)", "| policy | kind | paper-8, motion hold | paper-8, motion drift |",
                    "| policy | seeds | episodes per seed (refined) | D (dB, higher better) |"):
        assert heading in text, heading
    for a in re.findall(r"\]\(#([a-z0-9-]+)\)", text):  # every in-page link has its anchor
        assert f'<a id="{a}"></a>' in text, a
    # the variants section needs a plain policy of the algorithm: none here
    assert "## What each variant changes" not in text and "(#variants)" not in text
    figs = {p.name for p in (out / "figures").glob("*.png")}
    assert {"consensus_paper-8.png", "noise_paper-8.png", "speed_paper-8.png", "speed_paper-8_drift.png",
            "beam_paper-8_drift.png", "speed_all_paper-8.png", "speed_fixed_paper-8_drift.png"} <= figs
    assert (out / "figures" / "consensus_paper-8.png").stat().st_size > 5000
    # the consensus scenarios share the plain scenario's oracle reference (sharing changes observations only)
    refs = sorted(p.name.rsplit("-", 1)[0] for p in (out / "cells" / "_reference").glob("*.json"))
    assert refs == ["paper-8_dryden_v5", "paper-8_dryden_v5_delay1", "paper-8_dryden_v5_drift", "paper-8_dryden_v5_pb0.01"]
    cell = json.loads(next((out / "cells" / "consensus_rule").glob("*_range40_cr1-*.json")).read_text())
    assert cell["key"]["env"]["shared"] == "phasor" and cell["key"]["env"]["consensus_rounds"] == 1
    mtimes = {c: c.stat().st_mtime_ns for c in (out / "cells").rglob("*.json")}

    exp = load_experiment(cfg_path)
    runner = Runner(exp, out, trainer=no_train, evaluate=no_eval, reference=no_eval, log=lambda s: None)
    runner.run()
    assert runner.cells.evaluated == 0 and {c: c.stat().st_mtime_ns for c in (out / "cells").rglob("*.json")} == mtimes
    # a copy of only the resumable files (what a later sitting carries) resumes with nothing to train or evaluate
    listed = capsys_lines(capsys, ["--config", str(cfg_path), "--out", str(out), "--resumable-files"])
    assert [Path(x) for x in listed] == resumable_files(out) and (out / "experiment.yaml") in resumable_files(out)
    copy = tmp_path / "copy"
    for f in resumable_files(out):
        (copy / f.relative_to(out)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, copy / f.relative_to(out))
    assert not list(copy.rglob("events.out.tfevents*")) and not (copy / "report.md").exists()
    again = Runner(exp, copy, trainer=no_train, evaluate=no_eval, reference=no_eval, log=lambda s: None)
    again.run()
    assert again.cells.evaluated == 0 and again.cells.reused > 0
    # a changed variant for a finished run is an error, not a silent reuse
    with pytest.raises(SystemExit, match="different config .*train.total_env_steps"):
        compare.main(["--config", str(cfg_path), "--out", str(out), "--no-progress",
                      "--set", "variants.mappo_phasor.train.total_env_steps=50"])
    with pytest.raises(SystemExit, match="mappo_phasor is evaluated with shared: centroid on paper-8"):
        compare.main(["--config", str(cfg_path), "--out", str(out), "--set", "variants.mappo_phasor.env.shared=centroid"])
    # adding a motion, a rounds value or a delay only adds cells: everything above is reused
    seen = []

    def spy(policy, cfg, **k):
        seen.append((policy.name if hasattr(policy, "name") else "learned", cfg.consensus_rounds))
        from marl_vaa.evaluate import evaluate_policy
        return evaluate_policy(policy, cfg, **k)

    more = load_experiment(cfg_path, sets=["generalisation.consensus.rounds=[1, 2, exact]"])
    Runner(more, out, trainer=no_train, evaluate=spy, log=lambda s: None).run()
    assert sorted(r for _, r in seen) == [2, 2]


def _cache_rows(path) -> list[str]:
    class Cache(CellCache):
        def _fingerprint(self, source):  # no trained policy files: the run label stands for their bytes
            return source if isinstance(source, str) else source.label

    exp = load_experiment(path)
    cache = Cache(exp, Path("out") / exp.name, log=lambda s: None)
    rows = []
    for src, sc in [c for p in exp.presets for c in preset_cells(exp, p)] + cross_size_cells(exp):
        rows.append(str(cache._locate(src, sc)[-1]))
        key = {"env": env_key(exp.eval_env_config(sc)), "episodes": exp.episodes, "seed": exp.eval_seed}
        rows.append(f"ref {sc.label}-{digest(key)}")
    return rows


def test_paper_experiment_keeps_its_cell_and_reference_keys():
    """configs/experiments/paper.yaml names the same 752 cells and references as before motions, variants
    and sweeps existed (digest of every cell path and reference name), so its cache stays valid."""
    rows = _cache_rows(ROOT / "configs" / "experiments" / "paper.yaml")
    assert len(rows) == 1504
    assert hashlib.sha1("\n".join(rows).encode()).hexdigest() == "6d9c10f9bfa96ae59da0b1a6efa05ef68f5b6b16"


def test_comparison_experiment_validates_and_plans_both_settings():
    exp = load_experiment(ROOT / "configs" / "experiments" / "comparison.yaml")
    assert exp.presets == ["paper-8", "paper-16", "realistic-8", "realistic-16"] and exp.motions == ["hold", "drift"]
    for p in ("realistic-8", "realistic-16"):
        assert exp.eval_env_config(exp.ref_scenario(p)).beam_timing == "interval"
        for name in ("mappo_centroid", "mappo_phasor", "ppo_la_flat", "ppo_la_shared"):
            assert len(exp.seeds_of(name, p)) >= 5, (name, p)
    for p in ("paper-8", "paper-16"):
        assert exp.eval_env_config(exp.ref_scenario(p)).beam_timing == "decision"
    for n in exp.learned():
        assert all(len(exp.seeds_of(n, p)) >= 3 for p in exp.presets if exp.on_preset(n, p)), n
    fixed = {"static", "phase_rule", "consensus_rule", "kalman_rule", "kalman_consensus_rule", "oracle", "clairvoyant"}
    assert fixed <= set(exp.fixed_policies)
    assert {exp.algo_of(n) for n in exp.learned()} >= {"mappo", "ppo_la", "ppo", "ddpg", "sac", "dqn"}
    assert exp.consensus["rounds"] == [0, 1, 2, 5, "exact"] and len(exp.consensus["comm_range"]) == 2
    assert set(exp.noise) >= {"position_noise", "position_bias_sigma", "obs_delay_steps"}
    assert exp.noise["obs_delay_steps"] == [0, 1, 2] and exp.cross_size_groups == [["paper-8", "paper-16"],
                                                                                  ["realistic-8", "realistic-16"]]
    # the realistic headline learners get the longest budgets (the ablations the same, so that only the ablated
    # part differs); the SB3 baselines and the paper setting's learners shorter ones; the two tuned MAPPO
    # recipes and the centred phasor learner, on the realistic presets only, a longer one still (that learner
    # twice as long at 16 UAVs, its predictor frozen at half the budget on both)
    steps = lambda n, p: exp.train_config(exp.run_spec(n, p, 0), Path("o")).train["total_env_steps"]  # noqa: E731
    tuned = ("mappo_centroid_tuned", "mappo_phasor_tuned", "mappo_phasor_prior")
    for n in tuned:
        assert [p for p in exp.presets if exp.on_preset(n, p)] == ["realistic-8", "realistic-16"]
        assert steps(n, "realistic-8") > steps("mappo_centroid", "realistic-8") and len(exp.seeds_of(n, "realistic-8")) >= 3
    prior = {p: exp.train_config(exp.run_spec("mappo_phasor_prior", p, 0), Path("o")).train
             for p in ("realistic-8", "realistic-16")}
    assert [prior[p]["total_env_steps"] for p in prior] == [400000, 800000]
    assert all(t["aux_phasor_until"] * 2 == t["total_env_steps"] and t["actor_prior"] == "prediction" for t in prior.values())
    headline = [steps(n, p) for n in ("mappo_centroid", "mappo_phasor", "ppo_la_flat", "ppo_la_shared")
                for p in ("realistic-8", "realistic-16")]
    others = [steps(n, p) for n in exp.learned() if n not in tuned for p in exp.presets
              if exp.on_preset(n, p) and not (n in ("mappo_centroid", "mappo_phasor", "ppo_la_flat", "ppo_la_shared")
                                              and p.startswith("realistic"))]
    assert min(headline) >= max(others)
    ablations = [steps(n, "realistic-8") for n in ("mappo_mlp", "mappo_no_wind")]
    assert ablations == [steps("mappo_centroid", "realistic-8")] * 2
    shorter = [steps(n, p) for n in exp.learned() if n not in tuned for p in exp.presets
               if exp.on_preset(n, p) and n not in ("mappo_mlp", "mappo_no_wind") and not (
                   n in ("mappo_centroid", "mappo_phasor", "ppo_la_flat", "ppo_la_shared") and p.startswith("realistic"))]
    assert min(headline) > max(shorter)
    assert [p for p in exp.presets if exp.on_preset("mappo_mlp", p)] == ["realistic-8"]
    assert [p for p in exp.presets if exp.on_preset("clairvoyant", p)] == ["realistic-8", "realistic-16"]


@pytest.mark.parametrize("name", ["quick", "paper", "comparison", "eval_cost"])
def test_shipped_experiment_configs_validate(name):
    exp = load_experiment(ROOT / "configs" / "experiments" / f"{name}.yaml")
    assert exp.name == name and exp.runs() is not None


class _FakeCells:
    """Cells of a policy: D_dB per episode = the policy's base value + the episode index / 10 (two episodes)."""

    def __init__(self, base: dict):
        self.base = base

    def get(self, src, sc):
        name = src if isinstance(src, str) else src.label.rsplit("-", 1)[0].rsplit("-", 2)[0]
        d = self.base[name] + (getattr(src, "seed", 0) or 0) * 0.5
        eps = [{"D_dB": d + i / 10, "static_D_dB": 0.0, "oracle_D_dB": 4.0} for i in range(2)]
        return {"summary": {"D_dB": d + 0.05, "static_D_dB": 0.0, "oracle_D_dB": 4.0}, "episodes": eps}


def test_variants_section_sets_each_variant_beside_the_plain_policy(tmp_path):
    from marl_vaa.experiments.tables import preset_tables
    from marl_vaa.report.comparison import ComparisonReport

    exp = _exp(**{"variants.mappo_plain": {"algo": "mappo", "train": TINY_TRAIN, "seeds": [0, 1]},
                  "variants.mappo_phasor.seeds": [0, 1, 2],
                  "variants.mappo_mlp": {"algo": "mappo", "train": {**TINY_TRAIN, "recurrent": False,
                                                                    "total_env_steps": 20}}})
    cells = _FakeCells({"mappo_plain": 1.0, "mappo_phasor": 2.0, "mappo_mlp": 1.5, "static": 0.0,
                        "phase_rule": 1.2, "consensus_rule": 1.4, "oracle": 4.0})
    # progress rows (env steps 10, 20, 30, 40; reward = steps / 10 + seed, D = 2 x reward) of the runs
    for name, seeds, n_rows in (("mappo_plain", (0, 1), 4), ("mappo_mlp", (0,), 2)):
        for seed in seeds:
            run = tmp_path / "runs" / f"{name}-paper-8-s{seed}"
            run.mkdir(parents=True)
            run.joinpath("progress.csv").write_text("env_steps,reward_mean,D_dB\n" + "".join(
                f"{10 * i},{i + seed},{2 * (i + seed)}\n" for i in range(1, n_rows + 1)))
    rep = ComparisonReport(exp, tmp_path, cells)
    res = {("paper-8", m): preset_tables(exp, cells, "paper-8", m) for m in exp.eval_motions("paper-8")}
    text = "\n".join(rep.variants_section(res))
    assert "### mappo_phasor vs mappo_plain: what the one shared number carries" in text
    assert "Differs in: env.shared centroid → phasor." in text
    assert "### mappo_mlp vs mappo_plain: what memory (the LSTM) buys, the training budget (env steps)" in text
    assert "train.recurrent true → false; train.total_env_steps 40 → 20" in text
    assert "The training budgets differ: the difference mixes the change with the budget." in text
    # at the shorter budget (20 env steps): the plain runs' last rows up to 20 steps, mean over their seeds
    assert "At the same env steps (20, the shorter budget) on paper-8" in text
    assert "reward mappo_plain 2.00 ± 6.35, mappo_mlp 1.50;" in text and "D mappo_plain 4.00 ± 12.71 dB" in text
    # seeds 0, 1 of the plain policy (D 1.05, 1.55) vs 0, 1, 2 of the phasor one (2.05, 2.55, 3.05): +1.25 dB
    row = next(line for line in text.splitlines() if line.startswith("| paper-8 | hold | 2 / 3 |"))
    assert "| 1.25 ± " in row
    # two seeds against one: the mean difference without a CI (0.75 = 1.5 + 0.05 - 0.8 = 1.55 - 0.8)
    row = next(line for line in text.splitlines() if line.startswith("| paper-8 | drift | 2 / 1 |"))
    assert row.split(" | ")[5] == "0.25"
    setting = "\n".join(rep.settings_section(res))
    assert "| mappo_plain | decentralised, learned |" in setting and "| oracle | reference (knows the true state) |" in setting


def test_a_variants_motion_shapes_its_training_only():
    """A variant trained under motion: mixed is evaluated on each scenario's own motion, with the rest of
    its env (here displacement_frame: swarm) kept so that it sees what it was trained on."""
    exp = _exp(**{"variants.mixed": {"algo": "mappo", "env": {"motion": "mixed", "displacement_frame": "swarm"},
                                     "train": TINY_TRAIN}})
    hold, drift = exp.grid("paper-8")
    assert drift.motion == "drift"
    for sc, motion in ((hold, "hold"), (drift, "drift")):
        cfg = exp.eval_env_config(sc, "mixed")
        assert cfg.motion == motion and cfg.displacement_frame == "swarm"
        assert exp.eval_env_config(sc, "phase_rule").displacement_frame == "start"
    run = next(r for r in exp.runs() if r.name == "mixed")
    tc = exp.train_config(run, Path("out"))
    assert tc.env["motion"] == "mixed" and tc.env["displacement_frame"] == "swarm"
