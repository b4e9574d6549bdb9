"""The benchmark plumbing: interleaved timing, the markdown page, the CLI's errors, the GPU script's dry run."""

import json
import re
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from marl_vaa.bench import envsteps, timing
from marl_vaa.bench.trainer import at_marks, curves_markdown, curves_png, parse_setting

ROOT = Path(__file__).resolve().parent.parent


def test_interleaved_alternates_sides_and_keeps_the_best_repeat():
    order = []
    sides = {"a": (lambda: order.append("a"), 3), "b": (lambda: order.append("b"), 5)}
    out = timing.interleaved(sides, repeats=4, min_time=0.0)
    # warm-up a b, then a b | b a | a b | b a: both sides see the same stretch of machine load
    assert order == ["a", "b", "a", "b", "b", "a", "a", "b", "b", "a"]
    assert set(out) == {"a", "b"} and out["a"]["repeats"] == 4
    assert out["a"]["steps_per_s"] >= out["a"]["median_steps_per_s"] > 0
    with pytest.raises(ValueError, match="repeats"):
        timing.interleaved(sides, repeats=0)


def test_machine_records_load_and_threads():
    m = timing.machine()
    assert m["torch_threads"] == torch.get_num_threads() and len(m["load_average"]) == 3
    assert m["device"] == "cpu"


def test_variants_follow_the_envconfig_fields():
    import dataclasses

    from marl_vaa.config import EnvConfig

    names = {f.name for f in dataclasses.fields(EnvConfig)}
    assert envsteps.available_variants() == [v for v in envsteps.VARIANTS if all(k in names for k, _ in v)]
    assert envsteps.option_label((("beam_timing", "interval"), ("sidelobe_substeps", 1))) == \
        "beam_timing: interval, sidelobe_substeps: 1"


def _fake_bench() -> dict:
    m = {"cpu_cores": 2, "processor": "x86_64", "load_average": [3.5, 2.0, 1.0], "torch_threads": 1,
         "torch": "2.x", "python": "3.11", "device": "cpu"}
    core = {"N": 16, "B": 64, "P": 4096, "core_steps_per_s": 5000.0, "floor_steps_per_s": 10000.0,
            "supersuit_steps_per_s": 250.0, "core_over_floor": 0.5, "compiled_steps_per_s": 12000.0,
            "compiled_over_floor": 1.2, "compile_s": 9.87}
    faces = {"N": 16, "B": 1, "pettingzoo_1t_steps_per_s": 200.0, "pettingzoo_2t_steps_per_s": 150.0,
             "gymnasium_1t_steps_per_s": 210.0, "gymnasium_2t_steps_per_s": 160.0}
    trainer = {"config": "configs/mappo-paper-16.yaml", "N": 16, "B": 32, "ratio": 0.25, "trainer_steps_per_s": 1000.0,
               "core_steps_per_s": 4000.0, "rollout_s": 0.5, "core_s": 0.4, "learn_s": 1.0, "oracle_s": 0.03,
               "lstm_share_of_learn": 0.6, "train": {"epochs": 10, "minibatches": 1, "hidden": 64}}
    variants = [{"N": 16, "B": 64, "field": "beam_timing", "value": "interval", "available": False},
                {"N": 16, "B": 64, "field": "shared", "value": "phasor", "available": True,
                 "default_steps_per_s": 5000.0, "variant_steps_per_s": 4000.0, "variant_over_default": 0.8}]
    return {"date": "2026-01-01", "machine": m, "machine_after": {**m, "load_average": [4.0, 2.5, 1.1]},
            "repeats": 5, "min_time_s": 0.2, "core": [core], "faces": [faces], "trainer": [trainer],
            "variants": variants}


def test_markdown_states_load_threads_ratios_and_the_gpu_status():
    md = envsteps.to_markdown(_fake_bench(), "python -m marl_vaa.bench --x")
    assert "3.5, 2.0, 1.0" in md and "4.0, 2.5, 1.1" in md and "1 torch thread" in md
    assert "| 16 | 64 | 5,000 | 12,000 | 10,000 | 0.50x | 1.20x | 9.9 | 250 | 20.0x |" in md
    assert ("the eager core runs at **0.50x** the floor and the compiled one at **1.20x** (2.40x the eager core)"
            in md and not re.search(r"\bmet\b", md))
    assert "| mappo-paper-16.yaml | eager | 16 | 32 | 10 x 1 | 64 | 1,000 | 4,000 | 0.25x |" in md
    assert "| `beam_timing: interval` | not in this EnvConfig |" in md and "| 0.80x |" in md
    assert "not measured yet" in md
    assert "2 threads / 1 thread: PettingZoo 0.75x, Gymnasium 0.76x" in md


def test_cli_renders_the_page_from_json(tmp_path):
    src = tmp_path / "b.json"
    src.write_text(json.dumps({**_fake_bench(), "command": "python -m marl_vaa.bench --json b.json"}))
    envsteps.main(["--from-json", str(src), "--markdown", str(tmp_path / "b.md")])
    assert "`python -m marl_vaa.bench --json b.json`" in (tmp_path / "b.md").read_text()


@pytest.mark.parametrize("args, msg", [(["--sections", "core,gpu"], "unknown section"),
                                       (["--device", "cuda:7"] if not torch.cuda.is_available() else ["--bs", "0"],
                                        "CUDA" if not torch.cuda.is_available() else "B >= 1")])
def test_cli_bad_input_is_one_line(args, msg):
    with pytest.raises(SystemExit) as e:
        envsteps.main(args)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_setting_parser_and_curve_table(tmp_path):
    assert parse_setting("after:epochs=2,minibatches=4,hidden=32") == ("after", {"epochs": 2, "minibatches": 4, "hidden": 32})
    assert parse_setting("before:") == ("before", {})
    with pytest.raises(ValueError, match="key=value"):
        parse_setting("x:epochs")
    rows = [{"env_steps": 100 * (i + 1), "D_dB": float(i), "M_dB": -float(i), "reward_mean": 0.0, "wall_time_s": i}
            for i in range(10)]
    assert at_marks(rows, [500, 1000], window=2) == [3.5, 8.5]
    md = curves_markdown({"curves": {"a": rows, "b": rows}}, n_marks=2, window=2)
    assert "| 500 | 3.50 | -3.50 | 3.50 | -3.50 |" in md and "| 1000 | 8.50 |" in md
    curves_png({"config": "configs/mappo-paper-8.yaml", "curves": {"a": rows, "b": rows}}, tmp_path / "c.png")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


def test_gpu_check_dry_run_on_cpu(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    r = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_check.sh"), "--device", "cpu", "--out", str(tmp_path)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    data = json.loads((tmp_path / "bench_cpu.json").read_text())
    assert data["machine"]["device"] == "cpu" and [(c["N"], c["B"]) for c in data["core"]] == [(16, 2), (16, 4)]
    assert {Path(t["config"]).name for t in data["trainer"]} == {"mappo-paper-16.yaml", "ppo_la-paper-16.yaml"}
    assert all(t["trainer_steps_per_s"] > 0 and t["core_steps_per_s"] > 0 for t in data["trainer"])
    assert "not measured yet" in (tmp_path / "bench_cpu.md").read_text()
    bad = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_check.sh"), "--device", "tpu"], cwd=ROOT, env=env,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--device must be" in bad.stderr


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_bench_core_and_trainer():
    rows = envsteps.bench_core((16,), (64,), 4096, repeats=2, min_time=0.0, device="cuda")
    assert rows[0]["core_steps_per_s"] > 0 and rows[0]["floor_steps_per_s"] > 0
    from marl_vaa.bench.trainer import speed

    r = speed(str(ROOT / "configs" / "mappo-paper-8.yaml"), repeats=1, device="cuda",
              sets=["train.num_envs=4", "train.rollout_steps=10", "train.bptt_chunk=5", "train.epochs=1"])
    assert r["trainer_steps_per_s"] > 0 and r["ratio"] > 0


def test_merge_replaces_only_the_measured_sections_and_keeps_their_provenance():
    old = _fake_bench()
    new = {"date": "2026-02-02", "command": "python -m marl_vaa.bench --sections variants",
           "machine": {**old["machine"], "load_average": [0.5, 0.4, 0.3]},
           "variants": [{**old["variants"][1], "variant_over_default": 0.9}]}
    merged = envsteps.merge_sections(old, new)
    assert merged["core"] == old["core"] and merged["trainer"] == old["trainer"]
    assert merged["variants"][0]["variant_over_default"] == 0.9 and merged["date"] == old["date"]
    assert set(merged["sections_meta"]) == {"variants"}
    md = envsteps.to_markdown(merged, "python -m marl_vaa.bench --x")
    assert "*This section: `python -m marl_vaa.bench --sections variants` on 2026-02-02" in md
    assert md.count("*This section:") == 1


def test_core_split_groups_the_step_time():
    eager, compiled = envsteps.bench_split(8, 2, steps=3)
    assert (eager["kernel"], compiled["kernel"]) == ("eager", "compiled")
    for sp in (eager, compiled):
        assert abs(sum(sp["groups"].values()) - 1.0) < 1e-6
    assert "sin + cos" in eager["groups"] and "compiled kernel" not in eager["groups"]
    # the kernel is attributed a share of the step (its size depends on the machine's load: a profile, not a timing)
    assert compiled["groups"]["compiled kernel"] > 0.0
    md = envsteps.to_markdown({**_fake_bench(), "split": [eager, compiled]}, "python -m marl_vaa.bench")
    assert "| group | share of the step, eager | share of the step, compiled |" in md
    assert "| sin + cos |" in md and "Top operators, eager:" in md and "Top operators, compiled:" in md
    # a page measured before the compiled kernel (one split, no kernel) still renders
    old = {k: v for k, v in eager.items() if k != "kernel"}
    assert "Top operators, eager:" in envsteps.to_markdown({**_fake_bench(), "split": old}, "python -m marl_vaa.bench")


def test_core_row_without_compiled_kernel_and_the_compiled_error():
    data = _fake_bench()
    row = {k: v for k, v in data["core"][0].items() if not k.startswith("compile")}
    row["compiled_error"] = "sidelobe_kernel: compiled could not compile its kernel on cpu"
    md = envsteps.to_markdown({**data, "core": [row]}, "python -m marl_vaa.bench")
    assert "| 16 | 64 | 5,000 | - | 10,000 | 0.50x | - | - | 250 | 20.0x |" in md
    assert "The compiled kernel did not run here: sidelobe_kernel: compiled could not compile" in md
    assert "the eager core runs at **0.50x** the floor." in md


def test_trainer_section_compares_the_kernels():
    data = _fake_bench()
    row = data["trainer"][0]
    fast = {**row, "sidelobe_kernel": "compiled", "trainer_steps_per_s": 1300.0, "core_steps_per_s": 6500.0,
            "ratio": 0.2}
    md = envsteps.to_markdown({**data, "trainer": [row, fast]}, "python -m marl_vaa.bench")
    assert "| mappo-paper-16.yaml | compiled | 16 | 32 |" in md
    assert "the trainer runs 1.30x as fast as with the eager kernel (1 config). Its ratio to the core falls in every" in md
    assert "Trainer / core is 0.20-0.25x in all 2 rows" in md
    slower = {**fast, "core_steps_per_s": 3000.0, "ratio": 0.3}  # a compiled core that did not get faster
    md = envsteps.to_markdown({**data, "trainer": [row, slower]}, "python -m marl_vaa.bench")
    assert "the trainer runs 1.30x as fast as with the eager kernel (1 config). Where" in md


def test_curve_settings_reach_env_fields():
    from marl_vaa.bench.trainer import _load

    name, over = parse_setting("compiled:env.sidelobe_kernel=compiled,epochs=2")
    tc = _load("configs/mappo-paper-8.yaml", over)
    assert name == "compiled" and tc.train["epochs"] == 2 and tc.env_config().sidelobe_kernel == "compiled"
    with pytest.raises(ValueError, match="sidelobe_kernel"):
        _load("configs/mappo-paper-8.yaml", {"env.sidelobe_kernel": "fast"}).env_config()


def test_core_rows_of_the_compiled_kernel_alone_and_a_probe_that_fails(monkeypatch):
    data = _fake_bench()
    row = {k: v for k, v in data["core"][0].items() if not k.startswith("core") and k != "supersuit_steps_per_s"}
    md = envsteps.to_markdown({**data, "core": [row]}, "python -m marl_vaa.bench")
    assert "| 16 | 64 | - | 12,000 | 10,000 | - | 1.20x | 9.9 | - | - |" in md
    assert "At N = 16, B = 64 the compiled one at **1.20x** the floor." in md
    # no toolchain: the run measures the eager kernel only and says why; the compiled option rows are left out
    monkeypatch.setattr(envsteps, "compiled_probe", lambda device=None: "sidelobe_kernel: compiled could not compile")
    monkeypatch.setattr(envsteps, "bench_core", lambda *a, kernels=(), **k: [{"kernels": list(kernels)}])
    monkeypatch.setattr(envsteps, "VARIANTS", ((("sidelobe_kernel", "compiled"),),))
    out = envsteps.run(sections=("core", "variants"), kernels=("eager", "compiled"))
    assert out["compiled_error"].startswith("sidelobe_kernel: compiled") and out["core"] == [{"kernels": ["eager"]}]
    assert out["variants"][0]["available"] is False and "does not run here" in out["variants"][0]["reason"]
