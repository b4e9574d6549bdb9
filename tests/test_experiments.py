"""The experiments package: the planner, the cell cache (aggregation never evaluates), statistics over
seeds, and the runner with an injected evaluation function."""

import copy

import pytest
import torch

from marl_vaa.experiments import CellCache, MissingCell, Runner, Scenario, aggregate, load_experiment
from marl_vaa.experiments.plan import cross_size_cells, preset_cells
from marl_vaa.experiments.tables import generalisation_tables, preset_tables

torch.set_num_threads(1)

FIXED_ONLY = {
    "name": "fixed",
    "algos": [],
    "fixed_policies": ["static", "phase_rule"],
    "presets": ["paper-8"],
    "seeds": [0],
    "torch_threads": 1,
    "train_env": {"max_cycles": 4, "sampler_params": {"n_points": 64, "antipodal": True}},
    "eval": {"episodes": 3, "winds": ["constant", "dryden"], "speeds": [3.0, 6.0], "refined_episodes": 0},
    "generalisation": {"noise": {"position_noise": [0.0, 0.01]}, "noise_policies": ["phase_rule"]},
    "paper_values": {"swarms": 0},
}


def _cell(d_values):
    eps = [{"D_dB": d, "M_dB": -d, "reward": d, "recovery_fraction": 0.5, "separation_violations": 0.0}
           for d in d_values]
    mean = sum(d_values) / len(d_values)
    return {"summary": {"D_dB": mean, "M_dB": -mean, "reward": mean, "recovery_fraction": 0.5,
                        "separation_violations": 0.0, "latency_ms_per_decision": 1.0}, "episodes": eps}


def test_aggregate_over_seeds_or_pooled_episodes():
    two = aggregate({0: [_cell([1.0, 3.0])], 1: [_cell([5.0, 7.0])]}, "D_dB")
    assert (two.mean, two.n_seeds, two.basis) == (4.0, 2, "seeds") and two.ci > 0
    one = aggregate({0: [_cell([1.0, 3.0]), _cell([5.0, 7.0])]}, "D_dB")
    assert (one.mean, one.n_seeds, one.basis) == (4.0, 1, "episodes")
    none = aggregate({0: [_cell([1.0])]}, "M_refined_dB")
    assert none.n_seeds == 0 and none.basis == "none"


def test_planner_lists_every_cell_once():
    exp = load_experiment(data=FIXED_ONLY)
    cells = preset_cells(exp, "paper-8")
    assert len(cells) == len(set(cells))
    grid = [(p, Scenario("paper-8", w, v)) for p in ("static", "phase_rule") for w in ("constant", "dryden")
            for v in (3.0, 6.0)]
    noise = [("phase_rule", s) for s in exp.noise_scenarios("paper-8")]
    assert cells == grid + [c for c in noise if c not in grid]
    assert cross_size_cells(exp) == []


def test_tables_read_the_cache_and_never_evaluate(tmp_path):
    exp = load_experiment(data=FIXED_ONLY)

    def must_not_run(*a, **k):
        raise AssertionError("aggregation must not evaluate")

    cache = CellCache(exp, tmp_path, log=lambda s: None, evaluate=must_not_run, reference=must_not_run)
    with pytest.raises(MissingCell, match="static on paper-8_constant_v3 was not evaluated"):
        preset_tables(exp, cache, "paper-8")
    with pytest.raises(MissingCell):
        generalisation_tables(exp, cache)


def test_runner_evaluates_with_the_injected_function_then_tables_aggregate(tmp_path):
    exp = load_experiment(data=FIXED_ONLY)
    calls = []

    def fake_eval(policy, cfg, episodes, seed, **k):
        calls.append((policy.name, cfg.wind, cfg.wind_speed, cfg.position_noise))
        d = {"static": 1.0, "phase_rule": 2.0}[policy.name] + cfg.wind_speed
        return _cell([d - 1, d + 1] + [d] * (episodes - 2))

    def fake_reference(cfg, episodes, seed):
        return {"oracle_D_dB": [[0.0] * episodes] * cfg.max_cycles}

    runner = Runner(exp, tmp_path, trainer=None, evaluate=fake_eval, reference=fake_reference, log=lambda s: None)
    runner.run()
    assert len(calls) == 8 + 1 == runner.cells.evaluated  # the grid, and phase_rule with 0.01 m position noise
    t = preset_tables(exp, runner.cells, "paper-8")
    assert t["by_ws"][("phase_rule", "dryden", 6.0)]["D_dB"].mean == pytest.approx(8.0)
    assert t["overall"]["static"]["D_dB"].mean == pytest.approx(1.0 + 4.5)
    assert t["overall"]["static"]["D_dB"].basis == "episodes"
    gen = generalisation_tables(exp, runner.cells)
    assert len(gen["noise"]) == 2
    # a second runner on the same folder reuses every cell
    again = Runner(exp, tmp_path, evaluate=fake_eval, reference=fake_reference, log=lambda s: None)
    again.run()
    assert again.cells.evaluated == 0 and again.cells.reused == 9 and len(calls) == 9


def test_changed_setting_is_a_new_cell(tmp_path):
    d = copy.deepcopy(FIXED_ONLY)
    exp = load_experiment(data=d)
    exp2 = load_experiment(data=d, sets=["eval.episodes=4"])
    a = CellCache(exp, tmp_path, log=lambda s: None)
    b = CellCache(exp2, tmp_path, log=lambda s: None)
    sc = Scenario("paper-8", "dryden", 3.0)
    a.ensure("static", sc)
    with pytest.raises(MissingCell):
        b.get("static", sc)
    assert a.get("static", sc)["summary"]["episodes"] == 3


def test_experiments_and_report_import_only_downward_and_no_private_names():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "marl_vaa"
    above = {"experiments": ("report", "compare", "cli", "quickstart", "demo"),
             "report": ("compare", "cli", "quickstart", "demo")}
    for pkg, banned in above.items():
        for f in (root / pkg).glob("*.py"):
            for node in ast.walk(ast.parse(f.read_text())):
                if not isinstance(node, ast.ImportFrom):
                    continue
                base = {0: "", 1: f"marl_vaa.{pkg}.", 2: "marl_vaa."}[node.level]
                mod = base + (node.module or "")
                layer = mod.split(".")[1] if mod.startswith("marl_vaa.") else ""
                assert layer not in banned, f"{f.name} imports {mod} (a layer above {pkg})"
                assert not [a.name for a in node.names if a.name.startswith("_")], f"{f.name}: private import from {mod}"
    pattern = (root / "physics" / "pattern.py").read_text()
    assert "core" not in [n.module for n in ast.walk(ast.parse(pattern)) if isinstance(n, ast.ImportFrom)]


def test_cell_keys_of_first_release_scenarios_do_not_change_with_later_fields():
    """Cells cached before a field existed stay valid: a later field enters the key only when set."""
    from marl_vaa.config import load_env_config
    from marl_vaa.experiments.cells import FIRST_RELEASE_FIELDS, env_key

    paper = load_env_config("paper-8", wind="dryden")
    assert set(env_key(paper)) == FIRST_RELEASE_FIELDS
    realistic = env_key(load_env_config("realistic-8"))
    assert realistic["beam_timing"] == "interval" and set(realistic) > FIRST_RELEASE_FIELDS
