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

Every ``--eval-every`` env steps each learner's current policy is evaluated deterministically on the
same ``--eval-episodes`` held-out episodes of that scenario (evaluation seed
:data:`marl_vaa.evaluate.EVAL_SEED`); the target is the phase rule's D on those same episodes. A learner
reaches it at the first evaluation whose D is at least the target; its time to the target is its
training wall time up to that evaluation (rollouts and updates, the evaluations themselves excluded).
A learner that does not reach it within its budget is reported with its best evaluated D, and the
ratio then has a lower bound: SB3's whole training time over MAPPO's time to the target.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import date
from pathlib import Path
from typing import Optional


from .timing import machine, set_threads


def evaluated_D(policy, env_cfg, episodes: int) -> float:
    """Mean D (dB) of ``policy`` over ``episodes`` full held-out episodes of ``env_cfg`` (no refined M)."""
    from ..evaluate import evaluate_policy

    return float(evaluate_policy(policy, env_cfg, episodes=episodes, refined_steps=[], keep_steps=False)
                 ["summary"]["D_dB"])


def reach(rows: list[dict], target: float) -> dict:
    """First row whose evaluated D reaches ``target``: env steps and training seconds (None if never), best D."""
    hit = next((r for r in rows if r["D_dB"] >= target), None)
    out = {"best_D_dB": max(r["D_dB"] for r in rows) if rows else float("nan"),
           "final_env_steps": rows[-1]["env_steps"] if rows else 0,
           "final_wall_time_s": rows[-1]["wall_time_s"] if rows else 0.0}
    if hit is None:
        return {**out, "reached": False, "env_steps": None, "wall_time_s": None}
    return {**out, "reached": True, "env_steps": hit["env_steps"], "wall_time_s": hit["wall_time_s"]}


def mappo_curve(tc, env_steps: int, eval_every: int, eval_episodes: int) -> list[dict]:
    """Train the recurrent MAPPO of ``tc`` for ``env_steps``; a row (env steps, evaluated D, training seconds)
    after the update that passes each multiple of ``eval_every`` and after the last."""
    from ..algos.ppo import RecurrentPolicy, RecurrentPPO
    from ..envs.vector import SwarmVectorEnv

    cfg, env_cfg = tc.ppo_config(), tc.env_config()
    trainer = RecurrentPPO(SwarmVectorEnv(env_cfg, num_envs=cfg.num_envs, seed=tc.seed), cfg, seed=tc.seed)
    rows, train_s, next_eval = [], 0.0, eval_every
    while trainer.global_step < env_steps:
        t0 = time.perf_counter()
        trainer.update()
        train_s += time.perf_counter() - t0
        if trainer.global_step >= next_eval or trainer.global_step >= env_steps:
            next_eval += eval_every * max(1, (trainer.global_step - next_eval) // eval_every + 1)
            d = evaluated_D(RecurrentPolicy(trainer.net, env_config=env_cfg), env_cfg, eval_episodes)
            trainer.net.train()
            rows.append({"env_steps": trainer.global_step, "D_dB": d, "wall_time_s": train_s})
    print(f"mappo: {rows[-1]['env_steps']} env steps, {train_s:.0f} s of training, last D {rows[-1]['D_dB']:.2f} dB",
          file=sys.stderr, flush=True)
    return rows


def sb3_ppo_curve(env_cfg, num_envs: int, env_steps: int, seed: int, gamma: float, n_steps: int,
                  eval_every: int, eval_episodes: int) -> list[dict]:
    """SB3 PPO over SuperSuit for ``env_steps`` swarm transitions; a row (env steps, evaluated D, training
    seconds) at the first rollout end past each multiple of ``eval_every`` env steps and at the end."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from ..algos.sb3_baselines import SB3Policy, supersuit_vec_env

    n = env_cfg.n_uavs
    env = supersuit_vec_env(env_cfg, num_envs, seed)
    policy = None

    class Curve(BaseCallback):
        def _on_training_start(self):
            self.rows, self.next, self.paused, self.t0 = [], eval_every, 0.0, time.perf_counter()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            steps = self.num_timesteps // n
            if steps >= self.next:
                self.next += eval_every * max(1, (steps - self.next) // eval_every + 1)
                self._evaluate(steps)

        def _evaluate(self, steps: int) -> None:
            t = time.perf_counter()
            d = evaluated_D(policy, env_cfg, eval_episodes)
            self.rows.append({"env_steps": steps, "D_dB": d, "wall_time_s": t - self.t0 - self.paused})
            self.paused += time.perf_counter() - t

    cb = Curve()
    model = PPO("MlpPolicy", env, n_steps=n_steps, gamma=gamma, seed=seed, device="cpu", verbose=0)
    policy = SB3Policy(model, "ppo", n_agents=n, shared=True)
    model.learn(total_timesteps=env_steps * n, callback=cb)
    if not cb.rows or cb.rows[-1]["env_steps"] < model.num_timesteps // n:
        cb._evaluate(model.num_timesteps // n)
    env.close()
    print(f"sb3_ppo: {cb.rows[-1]['env_steps']} env steps, {cb.rows[-1]['wall_time_s']:.0f} s of training, "
          f"last D {cb.rows[-1]['D_dB']:.2f} dB", file=sys.stderr, flush=True)
    return cb.rows


def run(config: str, mappo_env_steps: int, sb3_env_steps: int, eval_every: int = 8000, eval_episodes: int = 8,
        sb3_num_envs: int = 8, sb3_n_steps: int = 128, sets: Optional[list[str]] = None) -> dict:
    """Target, both learning curves and the time each takes to reach the target."""
    from ..algos.policies import make_policy
    from ..train import load_train_config

    tc = load_train_config(config, sets=sets)
    env_cfg, ppo = tc.env_config(), tc.ppo_config()
    target = evaluated_D(make_policy("phase_rule"), env_cfg, eval_episodes)
    out = {"date": date.today().isoformat(), "machine": machine(), "config": config, "seed": tc.seed,
           "eval_every": eval_every, "eval_episodes": eval_episodes, "target_D_dB": target,
           "mappo": {"env_steps_budget": mappo_env_steps, "num_envs": ppo.num_envs},
           "sb3_ppo": {"env_steps_budget": sb3_env_steps, "num_envs": sb3_num_envs, "n_steps": sb3_n_steps,
                       "gamma": ppo.gamma}}
    out["mappo"]["curve"] = mappo_curve(tc, mappo_env_steps, eval_every, eval_episodes)
    out["sb3_ppo"]["curve"] = sb3_ppo_curve(env_cfg, sb3_num_envs, sb3_env_steps, tc.seed, ppo.gamma, sb3_n_steps,
                                            eval_every, eval_episodes)
    for k in ("mappo", "sb3_ppo"):
        c = out[k]["curve"]
        out[k].update(reach(c, target))
        out[k]["env_steps_per_s"] = c[-1]["env_steps"] / c[-1]["wall_time_s"] if c else float("nan")
    a, b = out["mappo"], out["sb3_ppo"]
    out["speedup"] = (b["wall_time_s"] / a["wall_time_s"]) if a["reached"] and b["reached"] else None
    # SB3 still short of the target after all its training time: MAPPO was at least that much sooner
    out["speedup_at_least"] = (b["final_wall_time_s"] / a["wall_time_s"]) if a["reached"] and not b["reached"] else None
    out.update(common_level(out))
    out["machine_after"] = machine()
    return out


def common_level(d: dict) -> dict:
    """The highest evaluated D both learners reach (the weaker one's best) and when each first reaches it:
    a level every run decides, reported beside (never instead of) the phase-rule target."""
    a, b = d["mappo"]["curve"], d["sb3_ppo"]["curve"]
    if not a or not b:
        return {"common_D_dB": None}
    level = min(max(r["D_dB"] for r in a), max(r["D_dB"] for r in b))
    ra, rb = reach(a, level), reach(b, level)
    return {"common_D_dB": level, "common_mappo": ra, "common_sb3_ppo": rb,
            "common_speedup": rb["wall_time_s"] / ra["wall_time_s"] if ra["wall_time_s"] else None}


TRAINING_NOTE = ("This page's time to the target counts deterministic evaluations on held-out episodes. "
                 "[training.md](training.md) shows every learner's learning curves in env steps (training-time, "
                 "sampled actions, several seeds), not a time to a level. The README's \"time to the phase rule's "
                 "D\" is this page's measure.")


def to_markdown(d: dict, command: str) -> str:
    """The page for one run."""
    m, ma = d["machine"], d["machine_after"]
    rows = []
    for k, label in (("mappo", "MAPPO, batched core"), ("sb3_ppo", "SB3 PPO via SuperSuit")):
        r = d[k]
        hit = (f"{r['env_steps']:,} | {r['wall_time_s']:.0f}" if r["reached"]
               else f"not within {r['final_env_steps']:,} | not within {r['final_wall_time_s']:.0f}")
        rows.append(f"| {label} | {r['env_steps_budget']:,} | {r['env_steps_per_s']:,.0f} | {hit} | "
                    f"{r['best_D_dB']:.2f} |")
    if d["speedup"] is not None:
        verdict = (f"MAPPO on the batched core reaches the phase rule's D **{d['speedup']:.1f}x** sooner in wall "
                   "time. Curves: the JSON beside this page.")
    elif d.get("speedup_at_least") is not None:
        lb = d["speedup_at_least"]
        verdict = (f"SB3 PPO did not reach the phase rule's D within its budget, so MAPPO on the batched core was "
                   f"at least **{lb:.1f}x** sooner in wall time (a lower bound: SB3's whole run over MAPPO's time to "
                   f"the target).")
    else:
        missed = [lab for k, lab in (("mappo", "MAPPO"), ("sb3_ppo", "SB3 PPO")) if not d[k]["reached"]]
        verdict = (f"{' and '.join(missed)} did not reach the phase rule's D within the budget, so the ratio is "
                   f"not decided by this run (best evaluated D in the table).")
    return "\n".join([
        "# Time to the phase rule's D: MAPPO against SB3 PPO through SuperSuit", "",
        f"Produced by `{command}` on {d['date']}: {m['cpu_cores']} CPU cores, torch {m['torch']}, "
        f"{m['torch_threads']} torch thread(s), load average {', '.join(map(str, m['load_average']))} at the start "
        f"and {', '.join(map(str, ma['load_average']))} at the end (the machine was shared: wall times move with "
        "the load; both learners ran in this one process, one after the other).", "",
        f"Scenario: the env block of `{d['config']}`, seed {d['seed']}. Every {d['eval_every']:,} env steps each "
        f"learner's policy is evaluated deterministically on the same {d['eval_episodes']} held-out episodes; the "
        f"target is the phase rule's D on them, **{d['target_D_dB']:.2f} dB**. Time to the target = training wall "
        "time (rollouts and updates, evaluations excluded) up to the first evaluation at or above it. SB3 PPO: "
        "MlpPolicy, one parameter-shared policy over the UAVs (each UAV an agent slot), "
        f"{d['sb3_ppo']['num_envs']} env copies, n_steps {d['sb3_ppo']['n_steps']}, gamma {d['sb3_ppo']['gamma']} "
        "(the MAPPO config's), SB3's other defaults. Higher D is better.", "",
        "| learner | env-step budget | env-steps/s | env steps to the target | seconds to the target | "
        "best evaluated D (dB) |", "|---|---|---|---|---|---|", *rows, "", verdict, "", TRAINING_NOTE, "",
        *_common_lines(d)])


def _common_lines(d: dict) -> list[str]:
    """The paragraph on the highest level both learners reach (empty for results without it)."""
    if d.get("common_D_dB") is None:
        return []
    a, b = d["common_mappo"], d["common_sb3_ppo"]
    return [f"Beside the target, the highest D both learners reach ({d['common_D_dB']:.2f} dB, the weaker one's best "
            f"evaluation): MAPPO first at {a['env_steps']:,} env steps after {a['wall_time_s']:.0f} s of training, "
            f"SB3 PPO at {b['env_steps']:,} env steps after {b['wall_time_s']:.0f} s: MAPPO on the batched core "
            f"**{d['common_speedup']:.1f}x** sooner in wall time"
            + (f", with {a['env_steps'] / b['env_steps']:.2f}x SB3's env steps." if b["env_steps"] else "."), ""]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.time_to_target", description=__doc__.split("\n")[0])
    p.add_argument("--config", default="configs/mappo-paper-8.yaml", help="MAPPO training YAML (default: %(default)s)")
    p.add_argument("--mappo-env-steps", type=int, default=128_000, help="MAPPO budget in env steps (default: %(default)s)")
    p.add_argument("--sb3-env-steps", type=int, default=200_000, help="SB3 PPO budget in env steps (default: %(default)s)")
    p.add_argument("--eval-every", type=int, default=8000, help="env steps between evaluations (default: %(default)s)")
    p.add_argument("--eval-episodes", type=int, default=8, help="held-out episodes per evaluation (default: %(default)s)")
    p.add_argument("--sb3-num-envs", type=int, default=8, help="SuperSuit env copies (default: %(default)s)")
    p.add_argument("--sb3-n-steps", type=int, default=128, help="SB3 PPO n_steps per agent slot (default: %(default)s)")
    p.add_argument("--set", action="append", default=None, help="dotted override of the MAPPO config, repeatable (default: none)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: %(default)s)")
    p.add_argument("--json", default=None, help="write the results to this JSON file (default: none)")
    p.add_argument("--markdown", default=None, help="write the page to this file (default: none)")
    p.add_argument("--from-json", default=None, help="render --markdown from this JSON without training (default: train)")
    a = p.parse_args(argv)
    for k in ("mappo_env_steps", "sb3_env_steps", "eval_every", "eval_episodes", "sb3_num_envs", "sb3_n_steps", "threads"):
        if getattr(a, k) < 1:
            p.error(f"--{k.replace('_', '-')} must be an integer >= 1, got {getattr(a, k)}")
    from ..artifacts import atomic_write_text

    if a.from_json:
        d = json.loads(Path(a.from_json).read_text())
        if "common_D_dB" not in d:
            d.update(common_level(d))
    else:
        if not Path(a.config).is_file():
            p.error(f"--config {a.config}: no such file")
        set_threads(a.threads)
        d = run(a.config, a.mappo_env_steps, a.sb3_env_steps, a.eval_every, a.eval_episodes, a.sb3_num_envs,
                a.sb3_n_steps, a.set)
        d["command"] = "python -m marl_vaa.bench.time_to_target " + " ".join(sys.argv[1:] if argv is None else argv)
        if a.json:
            atomic_write_text(Path(a.json), json.dumps(d, indent=1))
    if a.markdown:
        atomic_write_text(Path(a.markdown), to_markdown(d, d.get("command", "python -m marl_vaa.bench.time_to_target")))
    if not a.markdown and not a.json:
        print(to_markdown(d, d.get("command", "")))


if __name__ == "__main__":
    main()
