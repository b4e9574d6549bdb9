"""Train every algorithm on paper-8 and paper-16, evaluate on 20 held-out seeds, write docs/training.md.

    python train/training_report.py [--minutes 15] [--baseline-minutes 15] [--presets paper-8,paper-16]
                                    [--algos mappo,ppo_la,ppo,ddpg,sac,dqn] [--reuse]

Scenario: the configs/<algo>-<preset>.yaml files (moderate Dryden turbulence, position hold).
Each learned algorithm is trained once (seed 0) under a wall-time cap; the non-learning
policies static, phase_rule and oracle are evaluated on the same 20 held-out episodes. Also
measures the time for MAPPO (batched core) and for SB3 PPO with parameter sharing through
SuperSuit (the route a PettingZoo user would pick) to reach phase-rule-level D. Finished runs are
reused with --reuse, so the report can be built in several sittings.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from marl_vaa.evaluate import evaluate_policy, resolve_policy  # noqa: E402
from marl_vaa.runio import atomic_write_text, read_progress, write_json  # noqa: E402
from marl_vaa.compare import RunSpec, run_finished  # noqa: E402
from marl_vaa.train import ALGOS, load_train_config, train  # noqa: E402

LEARNED = ALGOS
FIXED = ("static", "phase_rule", "oracle")


def train_one(algo: str, preset: str, minutes: float, out: Path, reuse: bool, seed: int = 0) -> Path:
    run_dir = out / RunSpec(algo, preset, seed).label
    if reuse and run_finished(run_dir):
        return run_dir / "policy.pt"
    tc = load_train_config(ROOT / "configs" / f"{algo}-{preset}.yaml",
                           sets=[f"train.max_wall_time_s={minutes * 60}", f"run_dir={run_dir}", f"seed={seed}"])
    t0 = time.perf_counter()
    path = train(tc, progress=False, overwrite=True)  # not reused: train again
    print(f"trained {algo} on {preset} in {time.perf_counter() - t0:.0f} s", flush=True)
    return path


def supersuit_ppo_curve(preset: str, minutes: float, seed: int = 0, num_envs: int = 8) -> list[dict]:
    """SB3 PPO with parameter sharing over UAVs through SuperSuit; D_dB of the training steps vs wall time."""
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from marl_vaa.envs.pettingzoo_env import SwarmParallelEnv

    tc = load_train_config(ROOT / "configs" / f"mappo-{preset}.yaml")
    cfg = tc.env_config()
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(SwarmParallelEnv(cfg, seed=seed)), num_envs,
                                num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=seed)  # SuperSuit's SB3 wrapper has no seed(): seed the inner vector env
    n = cfg.n_uavs
    rows: list[dict] = []

    class Curve(BaseCallback):
        def _on_training_start(self):
            self.t0, self.buf = time.perf_counter(), []

        def _on_step(self):
            d = [i["D_dB"] for i in self.locals["infos"] if "D_dB" in i]
            self.buf.append(float(np.mean(d)))
            if len(self.buf) * 1 >= 50:  # one point per 50 vector steps
                rows.append({"env_steps": self.num_timesteps // n, "wall_time_s": time.perf_counter() - self.t0,
                             "D_dB": float(np.mean(self.buf))})
                self.buf = []
            return time.perf_counter() - self.t0 < minutes * 60

    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(seed)  # PPO(seed=...) would call the wrapper's missing seed()
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=256, gamma=0.0, learning_rate=3e-4, verbose=0)
    model.learn(total_timesteps=10**9, callback=Curve())
    return rows


def first_crossing(rows: list[dict], key: str, level: float, window: int = 3):
    """(env_steps, wall_time_s) when the rolling mean of ``key`` first reaches ``level``, else None."""
    vals = [r[key] for r in rows]
    for i in range(len(vals)):
        lo = max(0, i - window + 1)
        if np.nanmean(vals[lo : i + 1]) >= level:
            return rows[i]["env_steps"], rows[i]["wall_time_s"]
    return None


def plot_curves(curves: dict, preset: str, path: Path) -> None:
    from marl_vaa.envs.render import offscreen_pyplot

    plt = offscreen_pyplot()

    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5), dpi=90)
    for algo, rows in curves.items():
        if not rows:
            continue
        x = [r["env_steps"] for r in rows]
        w = [r["wall_time_s"] / 60 for r in rows]
        for j, key in enumerate(("D_dB", "M_dB", "reward_mean")):
            y = [r.get(key, float("nan")) for r in rows]
            axes[0, j].plot(x, y, label=algo)
            axes[1, j].plot(w, y, label=algo)
            axes[0, j].set_xlabel("env steps")
            axes[1, j].set_xlabel("wall time (min)")
            axes[0, j].set_ylabel(key)
            axes[1, j].set_ylabel(key)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"training curves on {preset} (moderate Dryden, position hold); training-time (stochastic) actions")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fmt(m, ci, digits=2):
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "n/a"
    return f"{m:.{digits}f} ± {ci:.{digits}f}" if ci == ci else f"{m:.{digits}f}"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=15.0, help="wall-time cap of each recurrent run (MAPPO, PPO-LA)")
    p.add_argument("--baseline-minutes", type=float, default=15.0, help="wall-time cap of each SB3 baseline run")
    p.add_argument("--presets", default="paper-8,paper-16")
    p.add_argument("--algos", default=",".join(LEARNED))
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--refined-episodes", type=int, default=5)
    p.add_argument("--supersuit-minutes", type=float, default=None, help="default: --minutes")
    p.add_argument("--supersuit-presets", default="paper-8", help="presets for the MAPPO vs SuperSuit timing")
    p.add_argument("--out", default=str(ROOT / "runs" / "training_report"))
    p.add_argument("--doc", default=str(ROOT / "docs" / "training.md"))
    p.add_argument("--reuse", action="store_true")
    p.add_argument("--from-json", action="store_true", help="only rewrite the doc from <out>/training_report.json")
    a = p.parse_args(argv)
    if a.from_json:
        saved = json.loads((Path(a.out) / "training_report.json").read_text())
        write_doc(saved["results"], argparse.Namespace(**saved["args"]), Path(a.doc))
        return
    torch.set_num_threads(2)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    algos = [x for x in a.algos.split(",") if x]
    results = {}
    for preset in a.presets.split(","):
        res = {"eval": {}, "curves": {}, "train": {}}
        for algo in algos:
            minutes = a.minutes if algo in ("mappo", "ppo_la") else a.baseline_minutes
            policy_path = train_one(algo, preset, minutes, out, a.reuse)
            pol = resolve_policy(str(policy_path))
            res["train"][algo] = {k: pol.meta.get(k) for k in ("env_steps", "wall_time_s", "finished")}
            res["curves"][algo] = read_progress(policy_path.parent)
        env_cfg = load_train_config(ROOT / "configs" / f"mappo-{preset}.yaml").env_config()
        for name in list(FIXED) + algos:
            pol = resolve_policy(name if name in FIXED else str(out / RunSpec(name, preset, 0).label / "policy.pt"))
            r = evaluate_policy(pol, env_config=env_cfg, episodes=a.episodes, refined_episodes=a.refined_episodes,
                                keep_steps=False)
            res["eval"][name] = r["summary"]
            print(preset, name, {k: round(r["summary"][k], 3) for k in ("D_dB", "M_dB", "reward", "recovery_fraction")},
                  flush=True)
        if "mappo" in algos and preset in a.supersuit_presets.split(","):
            ss_minutes = a.supersuit_minutes if a.supersuit_minutes is not None else a.minutes
            res["supersuit_ppo_curve"] = supersuit_ppo_curve(preset, ss_minutes)
        plot_curves(res["curves"], preset, Path(a.doc).parent / f"training_curves_{preset}.png")
        results[preset] = res
        write_json(out / "training_report.json", {"args": {k: v for k, v in vars(a).items() if k != "from_json"},
                                                  "results": results})
    write_doc(results, a, Path(a.doc))


def write_doc(results: dict, a, doc: Path) -> None:
    cmd = (f"python train/training_report.py --minutes {a.minutes:g} --baseline-minutes {a.baseline_minutes:g} "
           f"--presets {a.presets} --algos {a.algos} --episodes {a.episodes} --refined-episodes {a.refined_episodes}"
           + (f" --supersuit-minutes {a.supersuit_minutes:g}" if a.supersuit_minutes is not None else "")
           + f" --supersuit-presets {a.supersuit_presets}")
    L = ["# Training results", "",
         f"Produced by `{cmd}` on {date.today().isoformat()} ({os.cpu_count()} CPU cores, "
         f"{platform.machine()}, torch {torch.__version__}, 2 torch threads, CPU). One training seed (0) per "
         "algorithm; evaluation on the same held-out episodes for every policy (seed 1000003), deterministic "
         "actions (Beta mean / SB3 deterministic predict). ± is the 95% confidence interval over the "
         f"{a.episodes} evaluation episodes (not over training seeds: one seed here; see docs/results.md for seeds).",
         "",
         "Scenario: configs/<algo>-<preset>.yaml — moderate Dryden turbulence (W20 = 15.4 m/s) on a 5 m/s mean wind, "
         "position-hold motion, reward `db` = D_dB - M_dB - p0, M on the 4096-direction antipodal Fibonacci "
         "sampler; M refined = RefinedSampler (dense 2^22 Fibonacci + local refinement) at the last step of the first "
         f"{a.refined_episodes} episodes; M held-out = a randomly rotated 4096-point Fibonacci set at the same step.",
         "",
         "Why gamma = 0: the weights do not change where the UAVs fly or what they observe next, so the problem is a "
         "contextual bandit and any discount has the same optimal policy; gamma = 0 removes the variance of "
         "future rewards from the advantage. Truncation bootstrapping, GAE and the recurrent machinery are still "
         "exercised and tested (tests/test_ppo.py) and matter when gamma > 0.", ""]
    for preset, res in results.items():
        ev = res["eval"]
        L += [f"## {preset}", "", f"![training curves](training_curves_{preset}.png)", "",
              "| policy | D (dB) | M train sampler (dB) | M refined (dB) | M held-out (dB) | reward (db) | recovery fraction | "
              "train env steps | train wall (s) | train env-steps/s | latency (ms/decision) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, s in ev.items():
            tr = res["train"].get(name, {})
            steps, wall = tr.get("env_steps"), tr.get("wall_time_s")
            sps = f"{steps / wall:.0f}" if steps and wall else "-"
            L.append(f"| {name} | {fmt(s['D_dB'], s['D_dB_ci95'])} | {fmt(s['M_dB'], s['M_dB_ci95'])} | "
                     f"{fmt(s.get('M_refined_dB'), s.get('M_refined_dB_ci95', float('nan')))} | "
                     f"{fmt(s.get('M_heldout_dB'), s.get('M_heldout_dB_ci95', float('nan')))} | "
                     f"{fmt(s['reward'], s['reward_ci95'], 3)} | {fmt(s['recovery_fraction'], s['recovery_fraction_ci95'])} | "
                     f"{steps if steps else '-'} | {f'{wall:.0f}' if wall else '-'} | {sps} | "
                     f"{s['latency_ms_per_decision']:.4f} |")
        L.append("")
        pr = ev.get("phase_rule")
        targets = []
        if pr and "mappo" in ev:
            m = ev["mappo"]
            beat = m["reward"] > pr["reward"]
            within = m["D_dB"] >= pr["D_dB"] - 0.3
            targets.append(f"- MAPPO beats `phase_rule` on mean reward: **{'met' if beat else 'missed'}** "
                           f"({m['reward']:.3f} vs {pr['reward']:.3f}); within 0.3 dB of it on D: "
                           f"**{'met' if within else 'missed'}** ({m['D_dB']:.2f} vs {pr['D_dB']:.2f} dB); "
                           f"stretch 75% recovery: **{'met' if m['recovery_fraction'] >= 0.75 else 'missed'}** "
                           f"({m['recovery_fraction']:.0%}).")
        if "ppo_la" in ev:
            rf = ev["ppo_la"]["recovery_fraction"]
            targets.append(f"- PPO-LA >= 90% recovery fraction: **{'met' if rf >= 0.9 else 'missed'}** ({rf:.0%}).")
        if "supersuit_ppo_curve" in res and pr:
            lvl = pr["D_dB"]
            t_m = first_crossing(res["curves"].get("mappo", []), "D_dB", lvl)
            t_s = first_crossing(res["supersuit_ppo_curve"], "D_dB", lvl)
            desc = lambda t: f"{t[1]:.0f} s ({t[0]:.0f} env steps)" if t else "not reached within the budget"
            ratio = (t_s[1] / t_m[1]) if (t_m and t_s) else None
            last_s = res["supersuit_ppo_curve"][-1] if res["supersuit_ppo_curve"] else None
            extra = "" if t_s else (f"; SB3+SuperSuit reached D {last_s['D_dB']:.2f} dB after {last_s['wall_time_s']:.0f} s "
                                    f"({last_s['env_steps']:.0f} env steps)" if last_s else "")
            if ratio:
                verdict = f"{'met' if ratio >= 5 else 'missed'} ({ratio:.1f}x)"
            elif t_m and last_s:
                lower = last_s["wall_time_s"] / t_m[1]
                verdict = (f"met (at least {lower:.1f}x)" if lower >= 5 else
                           f"undecided: at least {lower:.1f}x, since SB3 + SuperSuit had not reached the level when its "
                           f"{last_s['wall_time_s']:.0f} s budget ended")
            else:
                verdict = "not measurable (MAPPO did not reach the level)"
            mappo_rows = res["curves"].get("mappo", [])
            thr = ""
            if mappo_rows and last_s:
                m_sps = mappo_rows[-1]["env_steps"] / mappo_rows[-1]["wall_time_s"]
                s_sps = last_s["env_steps"] / last_s["wall_time_s"]
                thr = (f" Training throughput in the same run: MAPPO {m_sps:.0f} env-steps/s, SB3 PPO through SuperSuit "
                       f"{s_sps:.0f} env-steps/s ({m_sps / s_sps:.1f}x).")
            targets.append(f"- Time to phase-rule-level D ({lvl:.2f} dB, training-time actions, rolling mean of 3 points): "
                           f"MAPPO on the batched core {desc(t_m)}; SB3 PPO with parameter sharing through SuperSuit "
                           f"{desc(t_s)}{extra}. Target >= 5x faster: **{verdict}**.{thr}")
        L += targets + [""]
    L += ["## What limits the results", "",
          "- The amplitude-only ceiling: the oracle row is the best any policy can do at each instant with the "
          "calibrated phases (PHYSICS.md); under moderate turbulence the UAVs move ~0.9 m RMS, so the phases at the "
          "BS are effectively random and even the oracle stays far below full coherence (9.03 / 12.04 dB).",
          "- Decentralised policies see only their own phase error: the local rule w_i = max(0, cos delta_i) is "
          "close to what a per-UAV policy can reach; going beyond it needs the others' phases (PPO-LA, oracle).",
          "- Budgets: runs are capped by wall time on 2 shared CPU cores; the learning curves show whether a run "
          "had converged when it was stopped.", ""]
    atomic_write_text(doc, "\n".join(L) + "\n")
    print(f"wrote {doc}")


if __name__ == "__main__":
    main()
