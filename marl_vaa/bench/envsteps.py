"""Env-steps/s of the batched core, the B = 1 faces and the recurrent trainer; every ratio timed interleaved.

    python -m marl_vaa.bench --json docs/performance.json --markdown docs/performance.md
    python -m marl_vaa.bench --from-json docs/performance.json --markdown docs/performance.md  # re-render only
    python -m marl_vaa.bench --device cuda --sections core --ns 16 --bs 1024,16384

Sections (``--sections``, default all that run on the device):
- ``core``: SwarmVectorEnv.step (decision timing) against the floor, N x P sin + cos evaluations
  per env-step on a [B, N, P] tensor, for every N in ``--ns`` and B in ``--bs``, with each sidelobe
  kernel of ``--kernels`` (``sidelobe_kernel``: eager torch operations, or one compiled kernel); at
  N = 16, B = 64 also SuperSuit's SB3 vector path when SuperSuit is installed.
- ``split``: where one core step's time goes at N = 16, B = 64, per kernel (self CPU time per torch
  operator under torch.profiler, grouped: sin + cos, matrix products, the compiled kernel, the rest;
  CPU only).
- ``faces``: PettingZoo ParallelEnv and Gymnasium ``marl_vaa/VAACentralised-v0`` stepped one env at
  a time (as SuperSuit and RLlib use them) with 1 and 2 torch threads (CPU only).
- ``trainer``: ``RecurrentPPO.update()`` against the core alone at the same N, B and scenario, for
  the shipped MAPPO / PPO-LA configs (:mod:`marl_vaa.bench.trainer`).
- ``variants``: the core with other EnvConfig options (``beam_timing: interval``,
  ``shared: phasor``) against the default at N = 16, B = 64, where this EnvConfig has those fields.

Every comparison alternates repeats of its sides in one process and keeps the best of
``--repeats`` (>= 5 by default) of each, so that a ratio survives a busy machine; the load
average and the torch thread count are stored with the rows. Scenario: paper-N preset, moderate
Dryden turbulence, position hold, the 4096-direction antipodal training sampler, oracle off (as in
training).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from datetime import date
from pathlib import Path

import numpy as np
import torch

from .timing import interleaved, machine, set_threads, timed

SCENARIO = dict(wind="dryden", wind_params={"intensity": "moderate"}, motion="hold", info_oracle=False)
SECTIONS = ("core", "split", "faces", "trainer", "variants")
TRAINER_CONFIGS = ("configs/mappo-paper-8.yaml", "configs/mappo-paper-16.yaml", "configs/ppo_la-paper-8.yaml",
                   "configs/ppo_la-paper-16.yaml")
#: EnvConfig options compared with the default core at N = 16, B = 64 when the fields exist: each a tuple of
#: (field, value) overrides. The second is the interval scoring the realistic presets use (M at the decision
#: instant and the end of the hold only); the first measures M at every sub-step as well.
VARIANTS = ((("beam_timing", "interval"),), (("beam_timing", "interval"), ("sidelobe_substeps", 1)),
            (("shared", "phasor"),), (("sidelobe_kernel", "compiled"),),
            (("beam_timing", "interval"), ("sidelobe_substeps", 1), ("sidelobe_kernel", "compiled")))
#: the sidelobe kernels of the core section (EnvConfig.sidelobe_kernel); "core" in the JSON rows is the eager one
KERNELS = ("eager", "compiled")
HEADLINE = (16, 64)


# ---------------------------------------------------------------------- sides
def core_side(n: int, b: int, device=None, **extra):
    """(fn, env_steps_per_call): one SwarmVectorEnv.step of B envs of N UAVs (auto-reset included)."""
    from ..envs import SwarmVectorEnv

    env = SwarmVectorEnv(num_envs=b, seed=0, preset=f"paper-{n}", device=device, **{**SCENARIO, **extra})
    env.reset(seed=0)
    g = torch.Generator(device=env.device).manual_seed(0)
    actions = torch.rand(b, n, generator=g, device=env.device)
    return (lambda: env.step(actions)), b


def floor_side(n: int, b: int, n_points: int, device=None):
    """(fn, B): the cost of a naive pattern evaluation, N x P sin + cos on a [B, N, P] float32 tensor."""
    g = torch.Generator(device=device or "cpu").manual_seed(0)
    x = torch.rand(b, n, n_points, generator=g, device=device) * 100.0
    return (lambda: (torch.sin(x), torch.cos(x))), b


def supersuit_side(n: int, b: int):
    """(fn, B): SuperSuit's SB3 vector path over B ParallelEnv copies (CPU, numpy)."""
    import supersuit as ss

    from ..envs import parallel_env

    vec = ss.pettingzoo_env_to_vec_env_v1(parallel_env(preset=f"paper-{n}", **SCENARIO))
    vec = ss.concat_vec_envs_v1(vec, b, num_cpus=0, base_class="stable_baselines3")
    vec.reset()
    actions = np.random.default_rng(0).random((b * n, 1), dtype=np.float32)
    return (lambda: vec.step(actions)), b


def _with_threads(fn, threads: int):
    def run():
        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            return fn()
        finally:
            torch.set_num_threads(before)
    return run


def pettingzoo_side(n: int):
    """(fn, 1): one ParallelEnv.step with dict actions (reset when the episode ends)."""
    from ..envs import parallel_env

    env = parallel_env(preset=f"paper-{n}", **SCENARIO)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = {a: rng.random(1, dtype=np.float32) for a in env.possible_agents}

    def step():
        if not env.agents:
            env.reset()
        env.step(actions)

    return step, 1


def gymnasium_side(n: int):
    """(fn, 1): one step of gymnasium.make("marl_vaa/VAACentralised-v0") (reset when the episode ends)."""
    import gymnasium

    import marl_vaa  # noqa: F401  (registers the id)

    env = gymnasium.make("marl_vaa/VAACentralised-v0", preset=f"paper-{n}", **SCENARIO)
    env.reset(seed=0)
    action = np.random.default_rng(0).random(n, dtype=np.float32)

    def step():
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()

    return step, 1


# ---------------------------------------------------------------------- sections
def bench_core(ns, bs, n_points: int, repeats: int, min_time: float, device=None, supersuit: bool = True,
               kernels=KERNELS) -> list[dict]:
    """Core vs floor (and SuperSuit at the headline size) for every (N, B), interleaved per row; each kernel of
    ``kernels`` is a side (``core``: eager; ``compiled``: its first step, the compilation, is timed apart)."""
    rows = []
    for n in ns:
        for b in bs:
            extra = {}
            try:
                sides = {}
                if "eager" in kernels:
                    sides["core"] = core_side(n, b, device)
                if "compiled" in kernels:
                    try:  # construction, reset and one step: the compilation (the reset measures M already)
                        (fn, steps), t_make = timed(lambda: core_side(n, b, device, sidelobe_kernel="compiled"), device)
                        extra["compile_s"] = t_make + timed(fn, device)[1]
                        sides["compiled"] = (fn, steps)
                    except torch.cuda.OutOfMemoryError:  # the row's own out-of-memory error, below
                        raise
                    except RuntimeError as e:  # no toolchain for torch.compile on this device: said in the row
                        extra["compiled_error"] = str(e)
                sides["floor"] = floor_side(n, b, n_points, device)
                if supersuit and (n, b) == HEADLINE and torch.device(device or "cpu").type == "cpu":
                    try:
                        sides["supersuit"] = supersuit_side(n, b)
                    except ImportError:
                        pass
                r = interleaved(sides, repeats=repeats, min_time=min_time, device=device)
            except torch.cuda.OutOfMemoryError:  # the sweep goes on with the next size
                sides = None
                torch.cuda.empty_cache()
                rows.append({"N": n, "B": b, "P": n_points, "error": "out of device memory"})
                _echo(rows[-1])
                continue
            row = {"N": n, "B": b, "P": n_points, **{f"{k}_steps_per_s": v["steps_per_s"] for k, v in r.items()},
                   **{f"{k}_median_steps_per_s": v["median_steps_per_s"] for k, v in r.items()}, **extra}
            for k in ("core", "compiled"):
                if k in r:
                    row[f"{k}_over_floor"] = row[f"{k}_steps_per_s"] / row["floor_steps_per_s"]
            rows.append(row)
            _echo(row)
            del sides
            if torch.device(device or "cpu").type == "cuda":
                torch.cuda.empty_cache()
    return rows


def bench_split(n: int, b: int, steps: int = 200, kernels=KERNELS) -> list[dict]:
    """Shares of one core step's self CPU time at N, B over ``steps`` steps (one episode by default), one
    row per sidelobe kernel."""
    from .opsplit import split

    return [{"N": n, "B": b, "steps": steps, "kernel": k,
             **split(core_side(n, b, "cpu", **({} if k == "eager" else {"sidelobe_kernel": k}))[0], steps)}
            for k in kernels]


def bench_faces(ns, repeats: int, min_time: float) -> list[dict]:
    """PettingZoo and Gymnasium at B = 1 with 1 and 2 torch threads, the four sides interleaved."""
    rows = []
    for n in ns:
        pz, gy = pettingzoo_side(n)[0], gymnasium_side(n)[0]
        sides = {f"{name}_{t}t": (_with_threads(fn, t), 1) for name, fn in (("pettingzoo", pz), ("gymnasium", gy))
                 for t in (1, 2)}
        r = interleaved(sides, repeats=repeats, min_time=min_time)
        row = {"N": n, "B": 1, **{f"{k}_steps_per_s": v["steps_per_s"] for k, v in r.items()}}
        rows.append(row)
        _echo(row)
    return rows


def bench_trainer(configs, repeats: int, device=None, sets=None, kernels=("eager",)) -> list[dict]:
    """Trainer vs core for each training config and sidelobe kernel (see :func:`marl_vaa.bench.trainer.speed`;
    trainer and core share the kernel); ``sets``: dotted overrides applied to every config (``train.num_envs=4``)."""
    from .trainer import speed

    rows = []
    for cfg in configs:
        for k in kernels:
            extra = [] if k == "eager" else [f"env.sidelobe_kernel={k}"]
            row = speed(cfg, repeats=repeats, device=device, sets=list(sets or []) + extra or None)
            rows.append(row)
            _echo(row)
    return rows


def available_variants() -> list[tuple]:
    """The VARIANTS whose fields all exist on this EnvConfig."""
    from ..config import EnvConfig

    names = {f.name for f in dataclasses.fields(EnvConfig)}
    return [v for v in VARIANTS if all(k in names for k, _ in v)]


def option_label(overrides) -> str:
    """``field: value, field: value`` of a variant's overrides."""
    return ", ".join(f"{k}: {v}" for k, v in overrides)


def compiled_probe(device=None) -> str | None:
    """None when the compiled sidelobe kernel runs on ``device`` (one step of an 8-UAV core), else why not."""
    try:
        core_side(8, 1, device, sidelobe_kernel="compiled")[0]()
    except torch.cuda.OutOfMemoryError:
        raise
    except RuntimeError as e:
        return str(e)
    return None


def bench_variants(n_points: int, repeats: int, min_time: float, device=None, compiled_error: str | None = None) -> list[dict]:
    """Each available variant against the default core at the headline size, interleaved (a compiled-kernel
    variant is left out, with the reason, when ``compiled_error`` says the kernel does not run here)."""
    n, b = HEADLINE
    rows = []
    present = available_variants()
    for overrides in VARIANTS:
        (field, value), label = overrides[0], option_label(overrides)
        if overrides not in present:
            rows.append({"N": n, "B": b, "field": field, "value": value, "option": label, "available": False})
            continue
        if compiled_error and ("sidelobe_kernel", "compiled") in overrides:
            rows.append({"N": n, "B": b, "field": field, "value": value, "option": label, "available": False,
                         "reason": "the compiled kernel does not run here"})
            continue
        sides = {"default": core_side(n, b, device), "variant": core_side(n, b, device, **dict(overrides))}
        r = interleaved(sides, repeats=repeats, min_time=min_time, device=device)
        row = {"N": n, "B": b, "field": field, "value": value, "option": label, "available": True,
               "default_steps_per_s": r["default"]["steps_per_s"], "variant_steps_per_s": r["variant"]["steps_per_s"]}
        row["variant_over_default"] = row["variant_steps_per_s"] / row["default_steps_per_s"]
        rows.append(row)
        _echo(row)
    return rows


def _echo(row: dict) -> None:
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()
                      if not isinstance(v, dict)}), flush=True)


def run(sections=SECTIONS, ns=(8, 16), bs=(1, 16, 64, 256), n_points: int = 4096, repeats: int = 5,
        min_time: float = 0.2, device=None, trainer_configs=TRAINER_CONFIGS, face_ns=(16,), trainer_sets=None,
        kernels=KERNELS) -> dict:
    """Every requested section; the machine's state is recorded before and after."""
    dev = torch.device(device or "cpu")
    out = {"date": date.today().isoformat(), "machine": machine(dev), "repeats": repeats, "min_time_s": min_time}
    compiled_error = compiled_probe(device) if "compiled" in kernels or "variants" in sections else None
    if compiled_error:  # measured with the eager kernel only; the page says why
        out["compiled_error"] = compiled_error
        print(json.dumps({"compiled_error": compiled_error}), flush=True)
        kernels = tuple(k for k in kernels if k != "compiled") or ("eager",)
    if "core" in sections:
        out["core"] = bench_core(ns, bs, n_points, repeats, min_time, device, kernels=kernels)
    if "split" in sections and dev.type == "cpu":
        out["split"] = bench_split(*HEADLINE, kernels=kernels)
        for sp in out["split"]:
            print(json.dumps({"split": sp["kernel"], **{k: round(v, 3) for k, v in sp["groups"].items()}}), flush=True)
    if "faces" in sections and dev.type == "cpu":
        out["faces"] = bench_faces(face_ns, repeats, min_time)
    if "trainer" in sections:
        out["trainer"] = bench_trainer(trainer_configs, repeats, device, trainer_sets, kernels)
    if "variants" in sections:
        out["variants"] = bench_variants(n_points, repeats, min_time, device, compiled_error)
    out["machine_after"] = machine(dev)
    return out


# ---------------------------------------------------------------------- markdown
def _section_note(data: dict, section: str) -> list[str]:
    """[] or the lines naming the command, date and load of a section measured apart from the page's header."""
    meta = data.get("sections_meta", {}).get(section)
    if not meta:
        return []
    la = meta["machine"]["load_average"]
    return [f"*This section: `{meta['command']}` on {meta['date']}, {meta['machine']['torch_threads']} torch "
            f"thread(s), load average {', '.join(map(str, la))} at its start.*", ""]


def merge_sections(old: dict, new: dict) -> dict:
    """``old`` bench JSON with the sections measured in ``new`` replaced; each replaced section records the
    command, date and machine state it was measured with (``sections_meta``)."""
    out = dict(old)
    meta = dict(old.get("sections_meta", {}))
    for k in SECTIONS:
        if k in new:
            out[k] = new[k]
            meta[k] = {"command": new.get("command", ""), "date": new["date"], "machine": new["machine"]}
    out["sections_meta"] = meta
    return out


def _f(x: float) -> str:
    return f"{x:,.0f}"


def to_markdown(data: dict, command: str, curves_md: str | None = None) -> str:
    """The docs/performance.md page from a bench JSON (``curves_md``: the learning-curve section)."""
    m, ma = data["machine"], data.get("machine_after", data["machine"])
    dev = m["device"] + (f" ({m['gpu']})" if "gpu" in m else "")
    present = [k for k in SECTIONS if data.get(k)]
    remeasured = present and all(k in data.get("sections_meta", {}) for k in present)
    if remeasured:  # every section was measured apart: each names its own command, date and load
        head = (f"{m['cpu_cores']} CPU cores ({m['processor']}), torch {m['torch']}, device {dev}. Each section was "
                "measured on its own and names its command, date, torch threads and load average; the machine was "
                "shared with other jobs, so absolute rates move with the load, and each ratio comes from its two sides "
                "timed in alternation in one process (best of several repeats), which is what makes it comparable "
                "across runs. The page is rendered from the bench JSON: `python -m marl_vaa.bench --from-json JSON "
                "--markdown PAGE`, with the `--curves-json` files of the learning-curve sections.")
    else:
        head = (f"Produced by `{command}` on {data['date']}: {m['cpu_cores']} CPU cores ({m['processor']}), torch "
                f"{m['torch']}, **{m['torch_threads']} torch thread(s)**, device {dev}. **Load average** (1, 5, 15 min) "
                f"{', '.join(map(str, m['load_average']))} at the start and {', '.join(map(str, ma['load_average']))} "
                f"at the end: the machine was shared with other jobs, so absolute rates move with the load; each ratio "
                f"below comes from its two sides timed in alternation in one process (best of {data['repeats']} "
                f"repeats of at least {data['min_time_s']} s each), which is what makes it comparable across runs.")
    lines = ["# Simulator and trainer performance", "", head, "",
        "Scenario: paper-N preset, moderate Dryden turbulence, position hold, M on the 4096-direction antipodal "
        "Fibonacci training sampler, oracle off (as in training). Env-steps/s = environment transitions per second "
        "(one transition moves all N UAVs); higher is better. Ratios are of env-steps/s.", ""]
    if data.get("core"):
        lines += _core_lines(data)
    if data.get("split"):
        lines += _split_lines(data)
    if data.get("faces"):
        lines += ["## B = 1 faces, one env at a time", "", *_section_note(data, "faces"),
                  "PettingZoo `parallel_env` and Gymnasium `marl_vaa/VAACentralised-v0` stepped one env at a "
                  "time (how SuperSuit and RLlib use them), with 1 and 2 torch threads, the four interleaved.", "",
                  "| N | PettingZoo, 1 thread (env-steps/s) | PettingZoo, 2 threads (env-steps/s) | Gymnasium, 1 thread "
                  "(env-steps/s) | Gymnasium, 2 threads (env-steps/s) |",
                  "|---|---|---|---|---|"]
        for r in data["faces"]:
            lines.append(f"| {r['N']} | {_f(r['pettingzoo_1t_steps_per_s'])} | {_f(r['pettingzoo_2t_steps_per_s'])} | "
                         f"{_f(r['gymnasium_1t_steps_per_s'])} | {_f(r['gymnasium_2t_steps_per_s'])} |")
        for r in data["faces"]:
            pz = r["pettingzoo_2t_steps_per_s"] / r["pettingzoo_1t_steps_per_s"]
            gy = r["gymnasium_2t_steps_per_s"] / r["gymnasium_1t_steps_per_s"]
            lines += ["", f"N = {r['N']}, 2 threads / 1 thread: PettingZoo {pz:.2f}x, Gymnasium {gy:.2f}x. " + (
                          "A B = 1 step is a few hundred small kernels that a second thread cannot split usefully; "
                          "on a busy machine it mostly waits for a core: single-env users (SuperSuit, RLlib "
                          "workers) are better served by `torch.set_num_threads(1)` per process."
                          if max(pz, gy) < 0.95 else "Here a second thread helped." if min(pz, gy) > 1.05 else
                          "Here a second thread made no real difference (within 5%); one thread per process leaves "
                          "the other core to other work.")]
        lines.append("")
    if data.get("trainer"):
        lines += ["## Recurrent trainer against the core", "", *_section_note(data, "trainer"),
                  "`trainer` = `RecurrentPPO.update()` (rollout + learning) of the shipped config; `core` = "
                  "`SwarmVectorEnv.step` alone at the same N, B and scenario; the two interleaved. The split "
                  "(seconds per update, each part timed alone): rollout (of which the core's own share), "
                  "learning (of which the LSTM forward + backward share, from torch.profiler), and the amplitude "
                  "oracle sampled for logging.", "",
                  "| config | kernel | N | B | epochs x minibatches | hidden | trainer (env-steps/s) | core (env-steps/s) | "
                  "trainer / core | rollout s "
                  "(core s) | learn s (LSTM share) | oracle s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in data["trainer"]:
            t = r["train"]
            lines.append(f"| {Path(r['config']).name} | {r.get('sidelobe_kernel', 'eager')} | {r['N']} | {r['B']} | "
                         f"{t['epochs']} x {t['minibatches']} | "
                         f"{t['hidden']} | {_f(r['trainer_steps_per_s'])} | {_f(r['core_steps_per_s'])} | "
                         f"{r['ratio']:.2f}x | {r['rollout_s']:.3f} ({r['core_s']:.3f}) | {r['learn_s']:.3f} "
                         f"({r.get('lstm_share_of_learn', float('nan')):.0%}) | {r['oracle_s']:.3f} |")
        lines += ["", _trainer_ratio_sentence(data["trainer"]) + _kernel_gain_sentence(data["trainer"])
                  + " Where the time goes: the LSTM "
                      "forward + backward over the BPTT chunks, once per epoch, is the largest part of the learning "
                      "phase (the Beta log-probability and entropy come next); the rollout adds the actor and critic "
                      "steps and the logging oracle to the core's own time. Fewer epochs cut the first where the "
                      "learning curve in env steps allows it"
                      + (" (learning curves below)." if curves_md else "."), ""]
    if curves_md:
        lines += [curves_md.rstrip(), ""]
    if data.get("variants") is not None:
        lines += ["## Core options at N = 16, B = 64", "", *_section_note(data, "variants"),
                  "| option | env-steps/s | default core (env-steps/s) | option / default |", "|---|---|---|---|"]
        for r in data["variants"]:
            label = r.get("option", f"{r['field']}: {r['value']}")
            if r["available"]:
                lines.append(f"| `{label}` | {_f(r['variant_steps_per_s'])} | "
                             f"{_f(r['default_steps_per_s'])} | {r['variant_over_default']:.2f}x |")
            else:
                lines.append(f"| `{label}` | {r.get('reason', 'not in this EnvConfig')} | - | - |")
        lines += ["", "`beam_timing: interval` scores the held weights at the decision instant and "
                      "`beam_substeps` = 5 points of the hold (D) and, with `sidelobe_substeps: 1` as in the realistic "
                      "presets, M at the decision instant and the end of the hold only; the end-of-hold sidelobe "
                      "terms serve the next decision instant, so that setting costs one sidelobe evaluation per step "
                      "like decision timing, plus the 5 motion sub-steps and 5 closed-form D. Without "
                      "`sidelobe_substeps` M is measured at every sub-step (five sidelobe evaluations per step)."
                      + _interval_sentence(data["variants"]), ""]
    if m["device"].startswith("cuda"):
        lines += ["## GPU", "", f"Measured on {dev} (rows above)."]
    else:
        lines += ["## GPU", "",
                  "GPU figures are **not measured yet**: the project has not been run on CUDA. "
                  "`scripts/gpu_check.sh` runs the CUDA tests and this bench with `--device cuda` sweeping B up to "
                  "16,384 at N = 16 on one GPU, writing JSON and markdown (`scripts/gpu_check.sh --device cpu` is "
                  "its small dry run)."]
    lines += ["", "On an accelerator the main-lobe mask is built without a host synchronisation: every direction "
                  "is tested with fixed-shape tensor operations (`BeamMeter.sync_free`, true off the CPU), where the "
                  "CPU tests only the directions near the BS direction after one data-dependent check; both give "
                  "the same mask (tests/test_physics.py)."]
    return "\n".join(lines) + "\n"


def _core_lines(data: dict) -> list[str]:
    """The core section: eager and compiled core against the floor (a JSON without compiled rows shows '-')."""
    rows = data["core"]
    lines = ["## Batched core against the sin/cos floor", "", *_section_note(data, "core"),
             "`eager` / `compiled` = `SwarmVectorEnv.step` (decision timing, auto-reset included, tensors in and out) "
             "with `sidelobe_kernel: eager` (torch operations, the default) and `compiled` (M's sidelobe search as "
             "one torch.compile'd kernel; the same M up to float rounding, tests/test_fused.py). `floor` = N x P sin "
             "+ cos evaluations per env-step on a [B, N, P] float32 tensor: the cost of a naive pattern evaluation "
             "(the antipodal sampler gets u and -u from one sin/cos evaluation, so the core can exceed it). The "
             "sides of a row are timed in alternation; `compile s` = the compiled side's construction, reset and first "
             "step, timed apart (the compilation, where this process had not compiled the kernel for these shapes "
             "yet: later rows of the same N mostly reuse it).", "",
             "| N | B | eager (env-steps/s) | compiled (env-steps/s) | floor (env-steps/s) | eager / floor | "
             "compiled / floor | compile s | SuperSuit SB3 path (env-steps/s) | eager / SuperSuit |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    dash = "-"
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['N']} | {r['B']} | {r['error']} | - | - | - | - | - | - | - |")
            continue
        eager, comp, ss = (r.get(f"{k}_steps_per_s") for k in ("core", "compiled", "supersuit"))
        ratio = lambda key: format(r[key], ".2f") + "x" if key in r else dash  # noqa: E731
        lines.append(
            f"| {r['N']} | {r['B']} | {_f(eager) if eager else dash} | {_f(comp) if comp else dash} | "
            f"{_f(r['floor_steps_per_s'])} | {ratio('core_over_floor')} | {ratio('compiled_over_floor')} | "
            f"{format(r['compile_s'], '.1f') if comp else dash} | {_f(ss) if ss else dash} | "
            f"{format(eager / ss, '.1f') + 'x' if ss and eager else dash} |")
    errors = sorted({r["compiled_error"] for r in rows if r.get("compiled_error")}
                    | ({data["compiled_error"]} if data.get("compiled_error") else set()))
    if errors:
        lines += ["", "The compiled kernel did not run here: " + "; ".join(errors) + "."]
    head = [r for r in rows if (r["N"], r["B"]) == HEADLINE and "error" not in r]
    if head:
        h, parts = head[0], []
        if "core_over_floor" in h:
            parts.append(f"the eager core runs at **{h['core_over_floor']:.2f}x** the floor")
        if "compiled_over_floor" in h:
            parts.append(f"the compiled one at **{h['compiled_over_floor']:.2f}x**" + (
                f" ({h['compiled_steps_per_s'] / h['core_steps_per_s']:.2f}x the eager core)" if "core_steps_per_s" in h
                else " the floor"))
        if parts:
            lines += ["", f"At N = {HEADLINE[0]}, B = {HEADLINE[1]} " + " and ".join(parts) + "."]
    return lines + [""]


def _split_lines(data: dict) -> list[str]:
    """The split section: shares of one core step per operator group, one table column per kernel."""
    splits = data["split"] if isinstance(data["split"], list) else [{**data["split"], "kernel": "eager"}]
    meta = data.get("sections_meta", {})
    same = meta.get("split") == meta.get("core")
    sp0 = splits[0]
    groups = list(dict.fromkeys(g for sp in splits for g in sp["groups"]))
    lines = [*([] if same else _section_note(data, "split")),
             f"Where one core step goes at N = {sp0['N']}, B = {sp0['B']} (section `split`: self CPU time per torch "
             f"operator over {sp0['steps']} steps under torch.profiler, which inflates the many small kernels "
             "somewhat; `compiled kernel` is the torch.compile'd sidelobe search):", "",
             "| group | " + " | ".join(f"share of the step, {sp['kernel']}" for sp in splits) + " |",
             "|---|" + "---|" * len(splits)]
    lines += [f"| {g} | " + " | ".join(f"{sp['groups'][g]:.0%}" if g in sp["groups"] else "-" for sp in splits) + " |"
              for g in groups]
    lines.append("")
    for sp in splits:
        lines.append(f"Top operators, {sp['kernel']}: " + ", ".join(
            f"{o['op'].replace('aten::', '')} {o['share']:.0%}" for o in sp["top_ops"][:8]) + ".")
    lines += ["", "Where the eager step goes: the antipodal sampler needs N x P / 2 sin and as many cos per "
                  "env-step, half the floor's work, but the eager search also writes the [B, N, P/2] cos and sin "
                  "tensors and reads them back for the products that sum the N elements for every direction, then "
                  "writes the pattern [B, P] before its maximum. The compiled kernel does the same arithmetic in one "
                  "pass over the directions with nothing stored per element; what is left beside it (closed-form D, "
                  "main-lobe mask, motion and wind, noisy estimates, observations) is a long tail of small "
                  "element-wise kernels.", ""]
    return lines


def _span(values: list[float]) -> str:
    """``0.51-0.54x`` (or ``0.51x`` when all are equal at two decimals) for a list of ratios."""
    lo, hi = f"{min(values):.2f}", f"{max(values):.2f}"
    return f"{lo}x" if lo == hi else f"{lo}-{hi}x"


def _trainer_label(row: dict) -> str:
    """``mappo-paper-8.yaml`` (eager kernel) or ``mappo-paper-8.yaml (compiled)``."""
    k = row.get("sidelobe_kernel", "eager")
    return Path(row["config"]).name + ("" if k == "eager" else f" ({k})")


def _kernel_gain_sentence(rows: list[dict]) -> str:
    """How much faster the trainer runs with the compiled kernel than with the eager one, config by config
    (empty when no config was measured with both)."""
    by = {(r["config"], r.get("sidelobe_kernel", "eager")): r for r in rows}
    pairs = [(by[(c, "eager")], by[(c, "compiled")]) for c, k in by if k == "eager" and (c, "compiled") in by]
    if not pairs:
        return ""
    gains = [c["trainer_steps_per_s"] / e["trainer_steps_per_s"] for e, c in pairs]
    falls = [e["ratio"] > c["ratio"] and c["core_steps_per_s"] > e["core_steps_per_s"] for e, c in pairs]
    why = (" Its ratio to the core falls in every config, because the core it is compared with got faster while "
           "the learning phase did not." if all(falls) else
           f" Its ratio to the core falls in {sum(falls)} of {len(falls)} configs, where the compiled core is the "
           "faster one while the learning phase is unchanged." if any(falls) else "")
    return (f" With `sidelobe_kernel: compiled` (trainer and core alike) the trainer runs {_span(gains)} as fast as "
            f"with the eager kernel ({len(gains)} config{'s' if len(gains) > 1 else ''})." + why)


def _trainer_ratio_sentence(rows: list[dict]) -> str:
    """Trainer / core of every config of the trainer section, those at or above one half apart from those below."""
    ratios = [r["ratio"] for r in rows]
    upper = [r for r in rows if r["ratio"] >= 0.5]
    lower = [r for r in rows if r["ratio"] < 0.5]
    n = len(rows)
    if not lower or not upper:
        body = f"Trainer / core is {_span(ratios)} in {'all ' if n > 1 else ''}{n} row{'s' if n > 1 else ''}"
    else:
        body = (f"Trainer / core is {_span([r['ratio'] for r in upper])} in {len(upper)} of {n} rows and "
                f"{' / '.join(format(r['ratio'], '.2f') + 'x' for r in lower)} for "
                f"{' / '.join(_trainer_label(r) for r in lower)}")
    if all(0.4 <= x <= 0.6 for x in ratios):
        return body + ": the environment is about half of a training update's time."
    return body + (f": the environment is {min(ratios):.0%}-{max(ratios):.0%} of a training update's time."
                   if len(ratios) > 1 else f": the environment is {ratios[0]:.0%} of a training update's time.")


def _interval_sentence(rows: list[dict]) -> str:
    """Interval timing against decision timing, with and without ``sidelobe_substeps: 1`` (empty when either
    row is missing or was not measured)."""
    by = {r.get("option", f"{r.get('field')}: {r.get('value')}"): r for r in rows if r.get("available")}
    one, every = by.get("beam_timing: interval, sidelobe_substeps: 1"), by.get("beam_timing: interval")
    if not one or not every:
        return ""
    return (f" Interval timing runs at {one['variant_over_default']:.2f}x decision timing at the same N and B with "
            f"`sidelobe_substeps: 1`, {every['variant_over_default']:.2f}x without it.")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa bench", description=__doc__.splitlines()[0])
    p.add_argument("--json", nargs="?", const="-", default=None, help="write the results as JSON to this file, or to stdout with no file (default: no JSON)")
    p.add_argument("--markdown", default=None, help="also write the markdown page to this file (default: none)")
    p.add_argument("--from-json", default=None, help="render --markdown from this bench JSON without measuring (default: measure)")
    p.add_argument("--curves-json", action="append", default=None,
                   help="learning-curve JSON from `python -m marl_vaa.bench.trainer curves` to include (repeatable; "
                        "a PNG of the same name beside it is linked; default: none)")
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma list of {', '.join(SECTIONS)} (default: %(default)s)")
    p.add_argument("--ns", default="8,16", help="swarm sizes N of the core section (default: %(default)s)")
    p.add_argument("--bs", default="1,16,64,256", help="batch sizes B of the core section (default: %(default)s)")
    p.add_argument("--kernels", default=",".join(KERNELS),
                   help=f"sidelobe kernels of the core and split sections, comma list of {', '.join(KERNELS)} (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=5, help="interleaved repeats per side, best is kept (default: %(default)s)")
    p.add_argument("--min-time", type=float, default=0.2, help="seconds per repeat and side (default: %(default)s)")
    p.add_argument("--device", default="cpu", help="torch device of the core and the trainer: cpu, cuda, cuda:1 (default: %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1: the machine is shared)")
    p.add_argument("--trainer-configs", default=",".join(TRAINER_CONFIGS), help="training YAMLs of the trainer section (default: %(default)s)")
    p.add_argument("--merge-into", default=None,
                   help="measure the --sections given and replace only those in this bench JSON (created if "
                        "missing; each replaced section keeps its own command, date and load), then render "
                        "--markdown from the merged file (default: none)")
    p.add_argument("--trainer-set", action="append", default=None,
                   help="dotted override of every trainer config, e.g. train.num_envs=4, repeatable (default: none)")
    a = p.parse_args(argv)
    try:
        sections = tuple(s for s in a.sections.split(",") if s)
        bad = sorted(set(sections) - set(SECTIONS))
        if bad:
            raise ValueError(f"unknown section(s) {bad}; allowed: {', '.join(SECTIONS)}")
        ns, bs = (tuple(int(x) for x in s.split(",")) for s in (a.ns, a.bs))
        kernels = tuple(k for k in a.kernels.split(",") if k)
        if not kernels or set(kernels) - set(KERNELS):
            raise ValueError(f"--kernels {a.kernels!r}: allowed a comma list of {', '.join(KERNELS)}")
        if a.repeats < 1 or a.min_time < 0 or min(ns) < 2 or min(bs) < 1:
            raise ValueError("need --repeats >= 1, --min-time >= 0, N >= 2 and B >= 1")
        dev = torch.device(a.device)
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"--device {a.device}: no CUDA device is available here; allowed: cpu")
        curves_md = None
        if a.curves_json:
            from .trainer import curves_markdown

            parts = ["## Learning curves: PPO settings and sidelobe kernels", "",
                     "Each section trains one config with several settings from the same seed and compares the "
                     "learning curves in env steps (and the wall time of each run).", ""]
            for path in a.curves_json:
                cj = json.loads(Path(path).read_text())
                parts.append(_curves_section(cj, path, curves_markdown(cj), a.markdown))
            curves_md = "\n".join(parts)
    except ValueError as e:
        raise SystemExit(f"marl-vaa bench: {e}") from None
    if a.from_json:
        data = json.loads(Path(a.from_json).read_text())
    else:
        set_threads(a.threads)
        data = run(sections, ns, bs, repeats=a.repeats, min_time=a.min_time, device=a.device,
                   trainer_configs=tuple(c for c in a.trainer_configs.split(",") if c), trainer_sets=a.trainer_set,
                   kernels=kernels)
        data["command"] = "python -m marl_vaa.bench " + " ".join(sys.argv[1:] if argv is None else argv)
    if a.merge_into and not a.from_json:
        target = Path(a.merge_into)
        data = merge_sections(json.loads(target.read_text()) if target.exists() else {}, data) \
            if target.exists() else data
        _atomic_write(target, json.dumps(data, indent=1))
    if a.json == "-":
        print(json.dumps(data, indent=1))
    elif a.json and not a.from_json:
        _atomic_write(Path(a.json), json.dumps(data, indent=1))
    if a.markdown:
        command = data.get("command", "python -m marl_vaa.bench")
        if a.from_json:
            command += "` (measured), rendered by `python -m marl_vaa.bench " + " ".join(
                sys.argv[1:] if argv is None else argv)
        _atomic_write(Path(a.markdown), to_markdown(data, command, curves_md))


def _curves_section(cj: dict, path: str, table: str, markdown_path=None) -> str:
    import os

    s = cj["settings"]
    desc = "; ".join(f"`{k}`: " + (_baseline_desc(k, v["from"], cj["config"]) if set(v) == {"from"} else
                                   ", ".join(f"{kk}={vv}" for kk, vv in v.items()) or "the config's own values")
                     for k, v in s.items())
    out = [f"### {Path(cj['config']).name}" + (f", seed {cj['seed']}" if cj.get("seed", 0) else "")
           + f": {' / '.join(s)}", "",
           f"`{cj.get('command', 'python -m marl_vaa.bench.trainer curves')}`: seed {cj.get('seed', 0)}, "
           f"{cj['env_steps']:,} env steps "
           f"per setting, {cj['machine']['torch_threads']} torch thread(s), load average "
           f"{', '.join(map(str, cj['machine']['load_average']))} at the start. Settings: {desc}.", "", table]
    png = Path(path).with_suffix(".png")
    if png.exists():
        rel = os.path.relpath(png, Path(markdown_path).parent if markdown_path else ".")
        out += ["", f"![learning curves]({rel})", ""]
    return "\n".join(out)


_HEX = re.compile(r"[0-9a-f]{7,40}")
_DESCRIBED = ("epochs", "minibatches", "hidden", "lr", "lr_schedule", "target_kl")


def _baseline_desc(name: str, source: str, config: str) -> str:
    """A ``--baseline`` setting's description from its ``from`` entry ("PATH (COMMAND)"): for a baseline named
    by a commit, that commit's training values of ``config`` (read with git) beside today's."""
    path, _, cmd = source.partition(" (")
    cmd = cmd[:-1] if cmd.endswith(")") else cmd
    if not _HEX.fullmatch(name):
        return f"from {path}, run by `{cmd}`"
    then = _git_train_block(name, config)
    values = ""
    if then is not None:
        from ..algos.ppo import PPOConfig

        default = PPOConfig()
        get = lambda block, k: block.get(k, getattr(default, k))  # noqa: E731
        kl = get(then, "lr_schedule") == "kl_adaptive"
        parts = [f"{get(then, 'epochs')} x {get(then, 'minibatches')}", f"hidden {get(then, 'hidden')}",
                 ("KL-adaptive " if kl else "") + f"lr {get(then, 'lr'):g}"] + (
                     [f"target KL {get(then, 'target_kl'):g}"] if kl else [])
        oe = get(then, "oracle_every")
        oe_text = f"its default {oe}" if "oracle_every" not in then else f"{oe}"
        try:
            import yaml

            now = (yaml.safe_load(Path(config).read_text()) or {}).get("train", {})
        except OSError:
            now = None
        if now is not None and all(get(then, k) == get(now, k) for k in _DESCRIBED):
            same = get(now, "oracle_every") == oe
            values = (f" ({', '.join(parts)}: today's values"
                      + ("" if same else f" except `oracle_every`, then {oe_text}") + ")")
        else:
            values = f" ({', '.join(parts)}, `oracle_every` {oe})"
    return (f"this config as it was at commit {name}{values}, with that commit's code, run by `{cmd}` and its "
            f"JSON kept as {path}")


def _git_train_block(commit: str, config: str):
    """The ``train:`` block of ``config`` at ``commit`` (None when git or the commit is not available)."""
    import subprocess

    try:
        text = subprocess.run(["git", "show", f"{commit}:{config}"], capture_output=True, text=True,
                              timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    if not text:
        return None
    import yaml

    return (yaml.safe_load(text) or {}).get("train", {})


def _atomic_write(path: Path, text: str) -> None:
    from ..runio import atomic_write_text

    atomic_write_text(path, text)


if __name__ == "__main__":
    main()
