"""The training study of docs/training.md: each algorithm trained once (one seed) on its own config
under a wall-time cap, evaluated beside the fixed policies on the same held-out episodes, and the
time for MAPPO (batched core) and for SB3 PPO with parameter sharing through SuperSuit (the route a
PettingZoo user would pick) to reach phase-rule-level D.

Unlike ``marl-vaa compare`` (many seeds, randomised training wind, a grid of scenarios), every run
here trains and is evaluated on its config's one scenario. ``train/training_report.py`` drives it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..evaluate import evaluate_policy, resolve_policy
from ..runio import read_progress
from ..train import RECURRENT_ALGOS, load_train_config, read_config_dir, train  # recurrent: --minutes, SB3: --baseline-minutes
from .runs import Trainer, run_finished
from .spec import RunSpec

FIXED = ("static", "phase_rule", "oracle")


def train_one(algo: str, preset: str, minutes: float, out: Path, reuse: bool, seed: int = 0,
              configs: Optional[Path] = None, trainer: Trainer = train) -> Path:
    """Train ``configs/<algo>-<preset>.yaml`` for at most ``minutes`` into ``out/<run label>`` (reuse a
    finished run there when ``reuse``); returns the policy file."""
    run_dir = Path(out) / RunSpec(algo, preset, seed).label
    if reuse and run_finished(run_dir):
        return run_dir / "policy.pt"
    tc = load_train_config(Path(configs or read_config_dir()) / f"{algo}-{preset}.yaml",
                           sets=[f"train.max_wall_time_s={minutes * 60}", f"run_dir={run_dir}", f"seed={seed}"])
    t0 = time.perf_counter()
    path = trainer(tc, progress=False, overwrite=True)  # not reused: train again
    print(f"trained {algo} on {preset} in {time.perf_counter() - t0:.0f} s", flush=True)
    return Path(path)


def supersuit_ppo_curve(preset: str, minutes: float, seed: int = 0, num_envs: int = 8,
                        configs: Optional[Path] = None) -> list[dict]:
    """SB3 PPO with parameter sharing over UAVs through SuperSuit: rows of env_steps, wall_time_s (s) and the
    training D_dB (dB) every 50 vector steps, for ``minutes`` of wall time."""
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed

    from ..envs.pettingzoo_env import SwarmParallelEnv

    tc = load_train_config(Path(configs or read_config_dir()) / f"mappo-{preset}.yaml")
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
            if len(self.buf) >= 50:  # one point per 50 vector steps
                rows.append({"env_steps": self.num_timesteps // n, "wall_time_s": time.perf_counter() - self.t0,
                             "D_dB": float(np.mean(self.buf))})
                self.buf = []
            return time.perf_counter() - self.t0 < minutes * 60

    set_random_seed(seed)  # PPO(seed=...) would call the wrapper's missing seed()
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=256, gamma=0.0, learning_rate=3e-4, verbose=0)
    model.learn(total_timesteps=10**9, callback=Curve())
    return rows


def first_crossing(rows: list[dict], key: str, level: float, window: int = 3):
    """(env_steps, wall_time_s) when the rolling mean of ``key`` over ``window`` rows first reaches
    ``level``, else None."""
    vals = [r[key] for r in rows]
    for i in range(len(vals)):
        lo = max(0, i - window + 1)
        if np.nanmean(vals[lo: i + 1]) >= level:
            return rows[i]["env_steps"], rows[i]["wall_time_s"]
    return None


def study_preset(preset: str, algos: list, minutes: float, baseline_minutes: float, out: Path, reuse: bool,
                 episodes: int, refined_episodes: int, supersuit_minutes: Optional[float] = None,
                 configs: Optional[Path] = None, trainer: Trainer = train,
                 evaluate: Callable[..., dict] = evaluate_policy) -> dict:
    """Train every algorithm of ``algos`` on ``preset``, evaluate them and the fixed policies on the same
    ``episodes`` held-out episodes; with ``supersuit_minutes``, also the SB3 + SuperSuit curve. Returns
    {"train": {algo: meta}, "curves": {algo: progress rows}, "eval": {policy: summary}[, "supersuit_ppo_curve"]}."""
    configs = Path(configs or read_config_dir())
    res = {"eval": {}, "curves": {}, "train": {}}
    for algo in algos:
        m = minutes if algo in RECURRENT_ALGOS else baseline_minutes
        policy_path = train_one(algo, preset, m, out, reuse, configs=configs, trainer=trainer)
        pol = resolve_policy(str(policy_path))
        res["train"][algo] = {k: pol.meta.get(k) for k in ("env_steps", "wall_time_s", "finished")}
        res["curves"][algo] = read_progress(policy_path.parent)
    env_cfg = load_train_config(configs / f"mappo-{preset}.yaml").env_config()
    for name in list(FIXED) + list(algos):
        pol = resolve_policy(name if name in FIXED else str(Path(out) / RunSpec(name, preset, 0).label / "policy.pt"))
        r = evaluate(pol, env_config=env_cfg, episodes=episodes, refined_episodes=refined_episodes, keep_steps=False)
        res["eval"][name] = r["summary"]
        print(preset, name, {k: round(r["summary"][k], 3) for k in ("D_dB", "M_dB", "reward", "recovery_fraction")},
              flush=True)
    if supersuit_minutes is not None and "mappo" in algos:
        res["supersuit_ppo_curve"] = supersuit_ppo_curve(preset, supersuit_minutes, configs=configs)
    return res
