"""The fixed-policy table: every hand-made policy and reference on the same held-out episodes.

    python train/fixed_policies.py [--episodes 50] [--steps 200] [--out out/baselines] [--page docs/baselines.md]

For every preset (realistic-8, realistic-16, paper-8, paper-16) and scenario (moderate Dryden
turbulence with position hold; linear shear with drift) it evaluates static, phase_rule,
velocity_rule, consensus_rule, kalman_rule, kalman_consensus_rule, oracle, clairvoyant_local,
clairvoyant_consensus and clairvoyant with ``evaluate.evaluate_policy`` on the same ``--episodes``
held-out episodes (evaluation seed ``evaluate.EVAL_SEED``; the oracle trace solved once per
scenario with ``evaluate.reference_trace``) and writes a markdown page with D and M (mean and 95%
CI over episodes; M on the training sampler, as in the step info). Every scenario runs with
``shared: phasor`` (the swarm's mean phasor, exact unless the preset sets ``consensus_rounds``) so
that the consensus rules have their shared number; the other policies do not read it.

Each cell (preset x scenario x policy) is written atomically to ``<out>/cells/<key>.json`` with its
full config; a rerun reuses the cells whose config, episodes and seed match, so an interrupted run
resumes. Deterministic: same arguments, same numbers (CPU, one torch thread).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.algos.policies import POLICY_NAMES, make_policy  # noqa: E402
from marl_vaa.config import load_env_config  # noqa: E402
from marl_vaa.evaluate import EVAL_SEED, evaluate_policy, reference_trace  # noqa: E402
from marl_vaa.runio import atomic_write_text, code_version, write_json  # noqa: E402

PRESETS = ("realistic-8", "realistic-16", "paper-8", "paper-16")
PRESET_STEPS = 200  #: max_cycles of every bundled preset (100 s in 0.5 s steps)
SCENARIOS = {
    "dryden-hold": {"wind": "dryden", "wind_params": {"intensity": "moderate"}, "motion": "hold"},
    "shear-drift": {"wind": "shear", "wind_params": {"profile": "linear"}, "motion": "drift"},
}
SCENARIO_LABELS = {"dryden-hold": "moderate Dryden turbulence, position hold",
                   "shear-drift": "linear shear, drift (the paper's motion)"}
POLICIES = ("static", "phase_rule", "velocity_rule", "consensus_rule", "kalman_rule", "kalman_consensus_rule",
            "oracle", "clairvoyant_local", "clairvoyant_consensus", "clairvoyant")
INFO = {
    "static": "none (the weights of t = 0)",
    "phase_rule": "own delta_hat_i",
    "velocity_rule": "own position + velocity estimates, shared centre (and its last value)",
    "consensus_rule": "own delta_hat_i, shared phasor psi_hat",
    "kalman_rule": "own position + velocity estimate history, shared centre history",
    "kalman_consensus_rule": "kalman_rule's + shared phasor psi_hat",
    "oracle": "**ceiling**: every true position at the decision instant",
    "clairvoyant_local": "**ceiling**: own true future phase over the hold",
    "clairvoyant_consensus": "**ceiling**: own true future phase + the true interval-mean common phase",
    "clairvoyant": "**ceiling**: every true future position over the hold",
}


def scenario_config(preset: str, scenario: str, steps: int):
    """The EnvConfig of one table column: preset + scenario + ``shared: phasor`` + ``max_cycles=steps``."""
    return load_env_config(preset, **SCENARIOS[scenario], shared="phasor", max_cycles=int(steps))


def run_reference(preset: str, scenario: str, cfg, episodes: int, seed: int, out: Path) -> dict:
    """The column's per-step oracle and static D (``evaluate.reference_trace``), cached like the cells."""
    path = out / "refs" / f"{preset}-{scenario}.json"
    key = json.loads(json.dumps({"config": cfg.to_dict(), "episodes": episodes, "seed": seed}))
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("key") == key:
            return old
    t0 = time.perf_counter()
    ref = {**reference_trace(cfg, episodes=episodes, seed=seed), "key": key}
    ref["wall_s"] = time.perf_counter() - t0
    write_json(path, ref)
    return ref


def run_cell(preset: str, scenario: str, policy: str, cfg, episodes: int, seed: int, ref: dict, out: Path,
             code: str) -> dict:
    """Evaluate one policy on one column, reusing ``<out>/cells/...json`` if its config, episodes and seed match
    (the cell records the code version, ``runio.code_version``, that computed it; the page lists them)."""
    path = out / "cells" / f"{preset}-{scenario}-{policy}.json"
    key = {"config": cfg.to_dict(), "episodes": episodes, "seed": seed, "policy": policy}
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("key") == json.loads(json.dumps(key)) and "code" in old:
            return old
    t0 = time.perf_counter()
    ref = {k: ref[k] for k in ("episodes", "seed", "oracle_D_dB", "static_D_dB")}
    res = evaluate_policy(make_policy(policy), cfg, episodes=episodes, seed=seed, refined_episodes=0,
                          keep_steps=False, reference=ref)
    s = res["summary"]
    cell = {"key": key, "code": code, "wall_s": time.perf_counter() - t0,
            **{k: s[k] for k in ("D_dB", "D_dB_ci95", "M_dB", "M_dB_ci95", "reward", "reward_ci95",
                                 "oracle_D_dB", "static_D_dB", "recovery_fraction", "latency_ms_per_decision")}}
    write_json(path, cell)
    return cell


def write_page(cells: dict, args, wall_s: float, page: Path) -> None:
    """The markdown page: one table per preset x scenario column."""
    L = ["# Fixed-policy baselines: the bar for the learners", "",
         "Every hand-made policy and every reference on the same held-out episodes. D and M in dB, mean and 95% "
         f"confidence interval over {args.episodes} episodes of {args.steps} steps (evaluation seed {args.seed}"
         + (f"; the presets' episodes have {PRESET_STEPS} steps, shortened here to fit the run on a shared 2-core "
            "machine" if args.steps != PRESET_STEPS else "") + "); "
         "D is the exact sphere directivity and M the maximum sidelobe level on the training sampler (the "
         "antipodal 4096-point Fibonacci set), both as the step info reports them: the mean over the hold interval "
         "under `beam_timing: interval` (realistic presets), at the decision instant under `decision` (paper "
         "presets). Policies and their equations: [policies.md](policies.md).", "",
         f"Produced by `{' '.join(['python', 'train/fixed_policies.py'] + args.argv)}` (one torch thread, "
         f"{wall_s / 60:.1f} min of wall time summed over the cells, on this machine's shared 2-core CPU, cells computed "
         f"by {', '.join(sorted({c['code'] for c in cells.values()}))}, page written {datetime.now(timezone.utc):%Y-%m-%d}). Every column runs with `shared: phasor` so that the consensus "
         "rules have the swarm's mean phasor; no other policy reads it. Rows marked **ceiling** use information "
         "no UAV has (true positions, or the future): they bound what any causal policy can reach. The bar a "
         "learner must clear in a column is its best causal row; a learner whose UAVs see only their own row and "
         "the shared centre (`shared: centroid`) competes with the rules that do not read the phasor "
         "(phase_rule, velocity_rule, kalman_rule), one with `shared: phasor` with all of them. Higher D is "
         "better, lower M is better; M > 0 dB means a sidelobe stronger than the beam toward the base station.", "",
         f"Compare a learner with these rows only on the same episodes ({args.episodes} here, evaluation seed "
         f"{args.seed}): the rules' D differs from one set of episodes to another, so pages that evaluate learners "
         "([training.md](training.md)) evaluate the rules beside them on their own episodes.", ""]
    for preset in args.presets:
        for scenario in args.scenarios:
            col = {p: cells.get((preset, scenario, p)) for p in args.policies}
            if not any(col.values()):
                continue
            cfg = scenario_config(preset, scenario, args.steps)
            L += [f"## {preset}, {SCENARIO_LABELS[scenario]}", "",
                  f"N = {cfg.n_uavs}, `beam_timing: {cfg.beam_timing}`"
                  + (f" (D: trapezoid mean over the decision instant and {cfg.beam_substeps} sub-steps of the hold; "
                     f"M: the same over the decision instant and "
                     f"{cfg.sidelobe_substeps or cfg.beam_substeps} evenly spaced sub-step(s) ending at the end of the hold)"
                     if cfg.beam_timing == "interval" else "")
                  + f", wind {cfg.wind} {cfg.wind_speed:g} m/s, motion {cfg.motion}, position noise "
                  f"{cfg.position_noise:g} m white + {cfg.position_bias_sigma:g} m bias, velocity noise "
                  f"{cfg.velocity_noise:g} m/s.", "",
                  "| policy | information used | D (dB) | M (dB) | cell wall time (s) |", "|---|---|---|---|---|"]
            for p in args.policies:
                c = col[p]
                if c is None:
                    L.append(f"| {p} | {INFO.get(p, '')} | not run | not run | |")
                    continue
                L.append(f"| {p} | {INFO.get(p, '')} | {c['D_dB']:.2f} ± {c['D_dB_ci95']:.2f} | "
                         f"{c['M_dB']:.2f} ± {c['M_dB_ci95']:.2f} | {c['wall_s']:.0f} |")
            L.append("")
    atomic_write_text(page, "\n".join(L))


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(prog="python train/fixed_policies.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=50, help="held-out episodes per cell (default: %(default)s)")
    p.add_argument("--steps", type=int, default=200, help="steps per episode, max_cycles (default: %(default)s)")
    p.add_argument("--seed", type=int, default=EVAL_SEED, help="seed of the held-out episodes (default: %(default)s)")
    p.add_argument("--presets", nargs="+", default=list(PRESETS), help=f"presets (default: {' '.join(PRESETS)})")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS),
                   help=f"scenarios (default and allowed: {' '.join(SCENARIOS)})")
    p.add_argument("--policies", nargs="+", default=list(POLICIES), help=f"fixed policies (default: {' '.join(POLICIES)})")
    p.add_argument("--out", default="out/baselines", help="folder of the cells (default: %(default)s)")
    p.add_argument("--page", default="docs/baselines.md", help="markdown page written (default: %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: %(default)s)")
    args = p.parse_args(argv)
    args.argv = argv
    bad = [s for s in args.scenarios if s not in SCENARIOS]
    if bad:
        raise SystemExit(f"fixed_policies: unknown scenario(s) {bad}; allowed: {', '.join(SCENARIOS)}")
    bad = [q for q in args.policies if q not in POLICY_NAMES]
    if bad:
        raise SystemExit(f"fixed_policies: unknown policy(s) {bad}; allowed: {', '.join(POLICY_NAMES)}")
    if args.episodes < 2 or args.steps < 1:
        raise SystemExit("fixed_policies: --episodes must be >= 2 (for a CI) and --steps >= 1")
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    cells, ref_wall, t_all = {}, {}, time.perf_counter()
    code = code_version()
    if "-dirty" in code:
        print(f"warning: {code}: uncommitted changes; the cells cannot name the code that produced them", flush=True)
    for preset in args.presets:
        for scenario in args.scenarios:
            try:
                cfg = scenario_config(preset, scenario, args.steps)
            except ValueError as e:
                raise SystemExit(f"fixed_policies: {e}")
            ref = run_reference(preset, scenario, cfg, args.episodes, args.seed, out)
            ref_wall[(preset, scenario)] = ref["wall_s"]
            print(f"{preset} {scenario}: reference {ref['wall_s']:.0f} s", flush=True)
            for pol in args.policies:
                c = run_cell(preset, scenario, pol, cfg, args.episodes, args.seed, ref, out, code)
                cells[(preset, scenario, pol)] = c
                print(f"  {pol:<22} D {c['D_dB']:6.2f} ± {c['D_dB_ci95']:.2f}  M {c['M_dB']:6.2f} ± "
                      f"{c['M_dB_ci95']:.2f}  ({c['wall_s']:.0f} s)", flush=True)
            write_page(cells, args, sum(c["wall_s"] for c in cells.values()) + sum(ref_wall.values()), Path(args.page))
    compute = sum(c["wall_s"] for c in cells.values()) + sum(ref_wall.values())
    write_page(cells, args, compute, Path(args.page))
    print(f"wrote {args.page} ({compute / 60:.1f} min of cells, {(time.perf_counter() - t_all) / 60:.1f} min this run)")


if __name__ == "__main__":
    main()
