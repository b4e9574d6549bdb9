"""Time to the phase rule's D: MAPPO on the batched core against SB3 PPO through SuperSuit, in one run.

    python -m marl_vaa.bench.time_to_target --config configs/mappo-paper-8.yaml \\
        --mappo-env-steps 128000 --sb3-env-steps 200000 --json docs/time_to_target.json \\
        --markdown docs/time_to_target.md

Both learners train on the scenario of the MAPPO config (its env block and seed), one after the
other in this process with the same torch threads:

- ``mappo``: the project's recurrent MAPPO (:class:`marl_vaa.algos.ppo.RecurrentPPO`) on the
  batched :class:`SwarmVectorEnv`, the config's own hyperparameters;
- ``sb3_ppo``: Stable-Baselines3 PPO (MlpPolicy) over SuperSuit's
  ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(parallel_env))``, the way PettingZoo users train
  one parameter-shared policy over every UAV (SB3's PPO defaults except the discount, which is the
  MAPPO config's, and ``n_steps``).

The target is the phase rule's mean training-scenario D (the same env config and seed, the rule
acting for ``--target-steps`` steps of ``num_envs`` envs). A learner reaches it at the first
learning-curve point where the mean D over the last ``--window`` env steps of its own rollouts (the
stochastic policy it trains, as its progress.csv logs it) is at least the target; the wall time to
that point includes everything the learner does (rollouts and updates). A learner that does not
reach it within its budget is reported as not reaching it, with its best windowed D.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from datetime import date
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from .timing import machine, set_threads


def phase_rule_D(env_cfg, num_envs: int, steps: int, seed: int) -> float:
    """Mean D (dB) of the phase rule over ``steps`` steps of ``num_envs`` envs of ``env_cfg`` (seeded)."""
    from ..algos.policies import make_policy
    from ..envs.vector import SwarmVectorEnv

    venv = SwarmVectorEnv(env_cfg.for_evaluation(info_oracle=False), num_envs=num_envs, seed=seed)
    policy = make_policy("phase_rule")
    obs, state, _ = venv.reset(seed=seed)
    policy.reset(num_envs)
    starts = torch.ones(num_envs, dtype=torch.bool)
    total = 0.0
    for _ in range(steps):
        w = policy.act(obs, state, venv.core, starts)
        obs, state, _, term, trunc, info = venv.step(w)
        total += float(info["D_dB"].mean())
        starts = term | trunc
    return total / steps


def windowed(rows: list[dict], window: int) -> list[float]:
    """Mean D_dB of the rows within the last ``window`` env steps up to each row (inclusive)."""
    out = []
    for i, r in enumerate(rows):
        vals = [q["D_dB"] for q in rows[: i + 1] if q["env_steps"] > r["env_steps"] - window]
        out.append(float(np.mean(vals)))
    return out


def reach(rows: list[dict], target: float, window: int) -> dict:
    """First row whose windowed D reaches ``target``: env steps and wall time (None if never), best windowed D."""
    w = windowed(rows, window)
    hit = next((i for i, v in enumerate(w) if v >= target), None)
    out = {"best_windowed_D_dB": max(w) if w else float("nan"), "final_env_steps": rows[-1]["env_steps"] if rows else 0,
           "final_wall_time_s": rows[-1]["wall_time_s"] if rows else 0.0}
    if hit is None:
        return {**out, "reached": False, "env_steps": None, "wall_time_s": None}
    return {**out, "reached": True, "env_steps": rows[hit]["env_steps"], "wall_time_s": rows[hit]["wall_time_s"]}


def sb3_ppo_curve(env_cfg, num_envs: int, env_steps: int, seed: int, gamma: float, n_steps: int,
                  log_every: int = 2000) -> list[dict]:
    """SB3 PPO over SuperSuit for ``env_steps`` swarm transitions; a row (env steps, D, wall time) every
    ``log_every`` env steps (D: the mean of the step infos since the last row)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from ..algos.sb3_baselines import supersuit_vec_env

    n = env_cfg.n_uavs
    env = supersuit_vec_env(env_cfg, num_envs, seed)

    class Curve(BaseCallback):
        def _on_training_start(self):
            self.t0, self.rows, self.acc, self.last = time.perf_counter(), [], [], 0

        def _on_step(self) -> bool:
            infos = self.locals.get("infos") or []
            vals = [i["D_dB"] for i in infos if "D_dB" in i and math.isfinite(i["D_dB"])]
            if vals:
                self.acc.append(float(np.mean(vals)))
            steps = self.num_timesteps // n
            if steps - self.last >= log_every and self.acc:
                self.last = steps
                self.rows.append({"env_steps": steps, "D_dB": float(np.mean(self.acc)),
                                  "wall_time_s": time.perf_counter() - self.t0})
                self.acc = []
            return True

    cb = Curve()
    model = PPO("MlpPolicy", env, n_steps=n_steps, gamma=gamma, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=env_steps * n, callback=cb)
    env.close()
    print(f"sb3_ppo: {cb.rows[-1]['env_steps'] if cb.rows else 0} env steps in "
          f"{cb.rows[-1]['wall_time_s'] if cb.rows else 0:.0f} s", file=sys.stderr, flush=True)
    return cb.rows


def run(config: str, mappo_env_steps: int, sb3_env_steps: int, window: int = 8000, target_steps: int = 200,
        sb3_num_envs: int = 8, sb3_n_steps: int = 128, sets: Optional[list[str]] = None) -> dict:
    """Target, both learning curves and the time each takes to reach the target."""
    from ..train import load_train_config
    from .trainer import curve

    tc = load_train_config(config, sets=sets)
    env_cfg, ppo = tc.env_config(), tc.ppo_config()
    t0 = time.perf_counter()
    target = phase_rule_D(env_cfg, ppo.num_envs, target_steps, tc.seed)
    out = {"date": date.today().isoformat(), "machine": machine(), "config": config, "seed": tc.seed,
           "window_env_steps": window, "target_D_dB": target, "target_s": time.perf_counter() - t0,
           "mappo": {"env_steps_budget": mappo_env_steps, "num_envs": ppo.num_envs},
           "sb3_ppo": {"env_steps_budget": sb3_env_steps, "num_envs": sb3_num_envs, "n_steps": sb3_n_steps,
                       "gamma": ppo.gamma}}
    out["mappo"]["curve"] = curve(config, {}, mappo_env_steps, sets)
    out["sb3_ppo"]["curve"] = sb3_ppo_curve(env_cfg, sb3_num_envs, sb3_env_steps, tc.seed, ppo.gamma, sb3_n_steps)
    for k in ("mappo", "sb3_ppo"):
        c = out[k]["curve"]
        out[k].update(reach(c, target, window))
        out[k]["env_steps_per_s"] = c[-1]["env_steps"] / c[-1]["wall_time_s"] if c else float("nan")
    a, b = out["mappo"], out["sb3_ppo"]
    out["speedup"] = (b["wall_time_s"] / a["wall_time_s"]) if a["reached"] and b["reached"] else None
    # SB3 still short of the target after all its wall time: MAPPO was at least that much sooner
    out["speedup_at_least"] = (b["final_wall_time_s"] / a["wall_time_s"]) if a["reached"] and not b["reached"] else None
    out["machine_after"] = machine()
    return out


def to_markdown(d: dict, command: str) -> str:
    """The page for one run."""
    m, ma = d["machine"], d["machine_after"]
    rows = []
    for k, label in (("mappo", "MAPPO, batched core"), ("sb3_ppo", "SB3 PPO via SuperSuit")):
        r = d[k]
        hit = (f"{r['env_steps']:,} | {r['wall_time_s']:.0f}" if r["reached"]
               else f"not within {r['final_env_steps']:,} | not within {r['final_wall_time_s']:.0f}")
        rows.append(f"| {label} | {r['env_steps_budget']:,} | {r['env_steps_per_s']:,.0f} | {hit} | "
                    f"{r['best_windowed_D_dB']:.2f} |")
    if d["speedup"] is not None:
        verdict = (f"MAPPO on the batched core reaches the phase rule's D **{d['speedup']:.1f}x** sooner in wall "
                   f"time (target >= 5x: {'met' if d['speedup'] >= 5 else 'not met'}).")
    elif d.get("speedup_at_least") is not None:
        lb = d["speedup_at_least"]
        verdict = (f"SB3 PPO did not reach the phase rule's D within its budget, so MAPPO on the batched core was "
                   f"at least **{lb:.1f}x** sooner in wall time (a lower bound: SB3's whole run over MAPPO's time to "
                   f"the target; target >= 5x: {'met' if lb >= 5 else 'not decided by this run'}).")
    else:
        missed = [lab for k, lab in (("mappo", "MAPPO"), ("sb3_ppo", "SB3 PPO")) if not d[k]["reached"]]
        verdict = (f"{' and '.join(missed)} did not reach the phase rule's D within the budget, so the ratio is "
                   f"not decided by this run (best windowed D in the table).")
    return "\n".join([
        "# Time to the phase rule's D: MAPPO against SB3 PPO through SuperSuit", "",
        f"Produced by `{command}` on {d['date']}: {m['cpu_cores']} CPU cores, torch {m['torch']}, "
        f"{m['torch_threads']} torch thread(s), load average {', '.join(map(str, m['load_average']))} at the start "
        f"and {', '.join(map(str, ma['load_average']))} at the end (the machine was shared: wall times move with "
        "the load; both learners ran in this one process, one after the other).", "",
        f"Scenario: the env block of `{d['config']}`, seed {d['seed']}. Target: the phase rule's mean D on it, "
        f"**{d['target_D_dB']:.2f} dB** (the rule acting in the same envs). A learner reaches it where the mean D "
        f"of its own training rollouts over the last {d['window_env_steps']:,} env steps first is at least the "
        "target; wall time from the start of its training, rollouts and updates included. SB3 PPO: MlpPolicy, one "
        f"parameter-shared policy over the UAVs (each UAV an agent slot), {d['sb3_ppo']['num_envs']} env copies, "
        f"n_steps {d['sb3_ppo']['n_steps']}, gamma {d['sb3_ppo']['gamma']} (the MAPPO config's), SB3's other "
        "defaults. Higher D is better.", "",
        "| learner | env-step budget | env-steps/s | env steps to the target | seconds to the target | "
        "best windowed D (dB) |", "|---|---|---|---|---|---|", *rows, "", verdict, ""])


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.time_to_target", description=__doc__.split("\n")[0])
    p.add_argument("--config", default="configs/mappo-paper-8.yaml", help="MAPPO training YAML (default: %(default)s)")
    p.add_argument("--mappo-env-steps", type=int, default=128_000, help="MAPPO budget in env steps (default: %(default)s)")
    p.add_argument("--sb3-env-steps", type=int, default=200_000, help="SB3 PPO budget in env steps (default: %(default)s)")
    p.add_argument("--window", type=int, default=8000, help="env steps of the moving window on D (default: %(default)s)")
    p.add_argument("--target-steps", type=int, default=200, help="steps the phase rule acts for the target (default: %(default)s)")
    p.add_argument("--sb3-num-envs", type=int, default=8, help="SuperSuit env copies (default: %(default)s)")
    p.add_argument("--sb3-n-steps", type=int, default=128, help="SB3 PPO n_steps per agent slot (default: %(default)s)")
    p.add_argument("--set", action="append", default=None, help="dotted override of the MAPPO config, repeatable (default: none)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: %(default)s)")
    p.add_argument("--json", default=None, help="write the results to this JSON file (default: none)")
    p.add_argument("--markdown", default=None, help="write the page to this file (default: none)")
    p.add_argument("--from-json", default=None, help="render --markdown from this JSON without training (default: train)")
    a = p.parse_args(argv)
    for k in ("mappo_env_steps", "sb3_env_steps", "window", "target_steps", "sb3_num_envs", "sb3_n_steps", "threads"):
        if getattr(a, k) < 1:
            p.error(f"--{k.replace('_', '-')} must be an integer >= 1, got {getattr(a, k)}")
    from ..artifacts import atomic_write_text

    if a.from_json:
        d = json.loads(Path(a.from_json).read_text())
    else:
        if not Path(a.config).is_file():
            p.error(f"--config {a.config}: no such file")
        set_threads(a.threads)
        d = run(a.config, a.mappo_env_steps, a.sb3_env_steps, a.window, a.target_steps, a.sb3_num_envs, a.sb3_n_steps,
                a.set)
        d["command"] = "python -m marl_vaa.bench.time_to_target " + " ".join(sys.argv[1:] if argv is None else argv)
        if a.json:
            atomic_write_text(Path(a.json), json.dumps(d, indent=1))
    if a.markdown:
        atomic_write_text(Path(a.markdown), to_markdown(d, d.get("command", "python -m marl_vaa.bench.time_to_target")))
    if not a.markdown and not a.json:
        print(to_markdown(d, d.get("command", "")))


if __name__ == "__main__":
    main()
