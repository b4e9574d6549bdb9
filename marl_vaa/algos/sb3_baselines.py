"""Stable-Baselines3 baselines on the same scenarios and metrics as the recurrent PPO.

- ``ppo`` (MlpPolicy, no LSTM), ``sac``, ``ddpg``: one centralised agent on
  :class:`CentralisedVecEnv`, a VecEnv adapter over one batched :class:`SwarmVectorEnv`
  (observation = global state, action = all N weights).
- ``dqn``: parameter sharing over the UAVs the way PettingZoo users do it: SuperSuit's
  ``pettingzoo_env_to_vec_env_v1(marl_vaa.parallel_env(config))`` + ``concat_vec_envs_v1(...,
  base_class="stable_baselines3")`` with ``action_mode="discrete"`` (each UAV a Discrete(n_levels)
  agent slot; weight = level / (n_levels - 1)).

Units: ``total_env_steps`` counts swarm transitions (one step of one swarm), the unit of
``PPOConfig.total_env_steps``; for DQN one swarm step is N agent-slot transitions in SB3's
``num_timesteps``. Both caps (env steps, wall time) are enforced by a callback.
"""

from __future__ import annotations

import inspect
import io
import math
import sys
import time
import types
import typing
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from ..config import EnvConfig
from ..envs.spaces import centralised_action_space, state_space
from ..envs.vector import SwarmVectorEnv
from ..physics.beam import OFF_WEIGHT
from ..runio import atomic_write_bytes, write_csv
from .policies import Policy, save_policy
from .registry import SB3_ACTION_MODES, SB3_ALGOS
from .registry import SB3_CENTRALISED_ALGOS as CENTRALISED_ALGOS

__all__ = ["CentralisedVecEnv", "SB3Policy", "train_sb3", "supersuit_vec_env", "SeedableSuperSuitVecEnv", "SB3_ALGOS", "CENTRALISED_ALGOS", "load_sb3_policy",
           "allowed_hyperparams", "check_hyperparams",
           "check_env_config", "RUN_SETTINGS"]
#: extra hyperparameters that are not SB3 constructor arguments
EXTRA_HYPERPARAMS = {"ddpg": ("action_noise_sigma",), "sac": (), "ppo": (), "dqn": ()}
_RESERVED = ("self", "policy", "env", "tensorboard_log", "seed", "device", "_init_setup_model")


def _algo_class(algo: str):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "ddpg": sb3.DDPG, "dqn": sb3.DQN}[algo]


def _check_algo(algo: str) -> None:
    if algo not in SB3_ALGOS:
        raise ValueError(f"unknown SB3 algorithm {algo!r}; allowed: {', '.join(SB3_ALGOS)}")


# ---------------------------------------------------------------------- the centralised VecEnv
class CentralisedVecEnv(VecEnv):
    """SB3 VecEnv over ONE batched :class:`SwarmVectorEnv` (B swarms stepped at once).

    Observation: the global state (Box float32 [S]); action: Box(0, 1, (N,)) weights, or
    MultiDiscrete([n_levels] * N) levels in the discrete action mode. ``dones = terminated |
    truncated``; at a time-limit truncation the env's info has ``TimeLimit.truncated = True`` and
    ``terminal_observation`` (the last state, numpy) so SB3 bootstraps, and the returned
    observation is already the first state of the next episode (SwarmVectorEnv auto-resets).
    Every info has the step's ``D_dB`` and ``M_dB`` (and ``oracle_D_dB`` with info_oracle).

    The B sub-environments share one simulator: ``get_attr``/``set_attr``/``env_method`` act on the
    SwarmVectorEnv once and return its result for every requested index. ``seed(s)`` reseeds the
    batched core at the next ``reset`` (one generator for all B swarms, so only ``s`` is used).
    """

    def __init__(self, env: SwarmVectorEnv | EnvConfig, num_envs: int = 16, seed: Optional[int] = None, device=None):
        self.venv = env if isinstance(env, SwarmVectorEnv) else SwarmVectorEnv(env, num_envs=num_envs, seed=seed,
                                                                                device=device)
        cfg = self.venv.config
        self.render_mode = None
        super().__init__(self.venv.num_envs, state_space(self.venv.state_dim), centralised_action_space(cfg))
        self._actions: Optional[np.ndarray] = None
        if seed is not None:
            self.seed(seed)

    @property
    def core(self):
        return self.venv.core

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def _metric_infos(self, info: dict) -> list[dict]:
        keys = [k for k in ("D_dB", "M_dB", "oracle_D_dB") if k in info]
        if not self.venv.config.info_oracle and "oracle_D_dB" in keys:
            keys.remove("oracle_D_dB")
        cols = {k: info[k].detach().cpu().numpy().astype(float) for k in keys}
        return [{k: float(cols[k][b]) for k in keys} for b in range(self.num_envs)]

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds else None
        _, state, info = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = self._metric_infos(info)
        return state.detach().cpu().numpy().astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        core = self.venv.core
        a = np.asarray(self._actions).reshape(self.num_envs, self.venv.n_agents)
        self._actions = None
        dtype = torch.long if self.venv.config.action_mode == "discrete" else core.dtype
        _, state, reward, term, trunc, info = self.venv.step(torch.as_tensor(a, device=core.device).to(dtype))
        obs = state.detach().cpu().numpy().astype(np.float32)
        term_np = term.detach().cpu().numpy().astype(bool)
        trunc_np = trunc.detach().cpu().numpy().astype(bool)
        dones = term_np | trunc_np
        infos = self._metric_infos(info)
        if dones.any():
            final = info["final_state"].detach().cpu().numpy().astype(np.float32) if "final_state" in info else None
            for b in np.flatnonzero(dones):
                infos[b]["TimeLimit.truncated"] = bool(trunc_np[b] and not term_np[b])
                if final is not None:
                    infos[b]["terminal_observation"] = final[b]
        return obs, reward.detach().cpu().numpy().astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release (the core lives in this process)."""

    def seed(self, seed: Optional[int] = None) -> Sequence[Optional[int]]:
        return super().seed(seed)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        idx = self._indices(indices)
        if attr_name == "render_mode":
            return [None] * len(idx)
        value = getattr(self.venv, attr_name)  # AttributeError if absent, as SB3 expects
        return [value] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._indices(indices)
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        idx = self._indices(indices)
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))


class SeedableSuperSuitVecEnv(VecEnvWrapper):
    """Gives SuperSuit's SB3 wrapper (which has no ``seed()``) one: ``seed(s)`` makes the next reset
    call the underlying ConcatVecEnv's ``reset(seed=s)`` (copy i gets seed s + i). SB3's algorithms
    call ``env.seed(seed)`` when built with a seed; without this they fail (docs/environments.md, "SuperSuit +
    Stable-Baselines3": pitfalls)."""

    def __init__(self, venv):
        super().__init__(venv)
        self._pending_seed: Optional[int] = None

    def seed(self, seed: Optional[int] = None):
        self._pending_seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        if self._pending_seed is not None:
            obs, infos = self.venv.venv.reset(seed=int(self._pending_seed))
            self.venv.reset_infos = infos
            self._pending_seed = None
            return obs
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":  # the SuperSuit chain cannot answer it: SB3 would warn
            n = self.num_envs if indices is None else len([indices] if isinstance(indices, int) else list(indices))
            return [getattr(self.venv, "render_mode", None)] * n
        return self.venv.get_attr(attr_name, indices)


def supersuit_vec_env(cfg: EnvConfig, num_envs: int, seed: int):
    """SB3 VecEnv of ``num_envs`` copies of the PettingZoo parallel env through SuperSuit, the way PettingZoo
    users train one parameter-shared policy over every agent (each UAV an agent slot), seedable by SB3."""
    import supersuit as ss

    from ..envs.pettingzoo_env import SwarmParallelEnv

    vec = ss.pettingzoo_env_to_vec_env_v1(SwarmParallelEnv(cfg, seed=seed))
    vec = ss.concat_vec_envs_v1(vec, num_envs, num_cpus=0, base_class="stable_baselines3")
    return VecMonitor(SeedableSuperSuitVecEnv(vec))


# ---------------------------------------------------------------------- callbacks
class _CapCallback(BaseCallback):
    """Stops learning after ``max_wall_time_s`` or once past ``max_env_steps`` swarm transitions; logs beam metrics.

    ``learn(total_timesteps)`` ends runs at the cap itself; this callback only catches PPO's last
    rollout overrunning it (when the cap is not a multiple of n_steps x num_envs: that partial rollout
    stops one vector step past the cap and is not trained on) and the wall-time cap.
    """

    def __init__(self, max_env_steps: int, max_wall_time_s: float, slots_per_env_step: int, progress: bool = False,
                 label: str = "sb3", n_levels: Optional[int] = None):
        super().__init__()
        self.n_levels = n_levels  # the discrete action mode's levels (weight = level / (n_levels - 1)); None: Box
        self.progress, self.label, self.bar = bool(progress), label, None
        self.max_env_steps, self.max_wall_time_s, self.slots = int(max_env_steps), float(max_wall_time_s), slots_per_env_step
        self.t0 = None
        self.stopped_by: Optional[str] = None
        self.log_every = 2000  # env steps per learning-curve row (progress.csv)

    @property
    def env_steps(self) -> int:
        return self.num_timesteps // self.slots

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()
        self.rows, self._acc, self._last_row = [], {}, 0
        if self.progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.max_env_steps, desc=self.label, unit="env-step", dynamic_ncols=True)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()

    #: SB3 logger keys of the last policy update -> progress.csv columns (and the sign that makes an entropy);
    #: SB3 PPO records them in train(), which runs after the dump of the previous iteration's logs, so they
    #: are there while the next rollout is collected
    UPDATE_STATS = {"train/entropy_loss": ("entropy", -1.0), "train/approx_kl": ("approx_kl", 1.0)}

    def _update_stats(self) -> dict:
        """The last update's policy entropy (nats, SB3's entropy summed over the action dimensions) and
        approximate KL, where the algorithm records them (PPO; {} for DDPG, SAC, DQN and before the first update)."""
        values = getattr(self.logger, "name_to_value", {}) or {}
        return {col: sign * float(values[key]) for key, (col, sign) in self.UPDATE_STATS.items() if key in values}

    def _off_fraction(self) -> Optional[float]:
        """Share of the UAVs the actions of this step switched off (weight < OFF_WEIGHT): the actions the
        algorithm sent to the env (PPO's clipped sample, the off-policy learners' noisy or epsilon-greedy
        action), as the env applies them (clipped to [0, 1], or level / (n_levels - 1))."""
        a = self.locals.get("clipped_actions", self.locals.get("actions"))
        if a is None:
            return None
        a = np.asarray(a, dtype=float)
        w = a / (self.n_levels - 1) if self.n_levels is not None else np.clip(a, 0.0, 1.0)
        return float(np.mean(w < OFF_WEIGHT))

    def _on_step(self) -> bool:
        infos = self.locals.get("infos") or []
        for k in ("D_dB", "M_dB", "oracle_D_dB"):
            vals = [i[k] for i in infos if k in i and math.isfinite(i[k])]
            if vals:
                self.logger.record_mean(f"beam/{k}", float(np.mean(vals)))
                self._acc.setdefault(k, []).append(float(np.mean(vals)))
        rewards = self.locals.get("rewards")
        if rewards is not None:
            self._acc.setdefault("reward_mean", []).append(float(np.mean(rewards)))
        off = self._off_fraction()
        if off is not None:
            self.logger.record_mean("beam/off_fraction", off)
            self._acc.setdefault("off_fraction", []).append(off)
        if self.bar is not None and self.env_steps > self.bar.n:
            self.bar.update(min(self.env_steps, self.max_env_steps) - self.bar.n)
        if self.env_steps - self._last_row >= self.log_every:  # one learning-curve row per log_every env steps
            self._last_row = self.env_steps
            row = {"env_steps": self.env_steps, "wall_time_s": round(time.perf_counter() - self.t0, 3)}
            row.update({k: float(np.mean(v)) for k, v in self._acc.items() if v})
            row.update(self._update_stats())
            self.rows.append(row)
            self._acc = {}
        if self.env_steps > self.max_env_steps:  # == is left to learn(): PPO still trains a full last rollout
            self.stopped_by = "env_steps"
            return False
        if time.perf_counter() - self.t0 >= self.max_wall_time_s:
            self.stopped_by = "wall_time"
            return False
        return True


# ---------------------------------------------------------------------- training
def _build_env(algo: str, cfg: EnvConfig, num_envs: int, seed: int):
    """(VecEnv for SB3, swarm transitions -> SB3 timesteps factor)."""
    if algo == "dqn":
        return supersuit_vec_env(cfg, num_envs, seed), cfg.n_uavs
    return VecMonitor(CentralisedVecEnv(cfg, num_envs=num_envs, seed=seed)), 1


def _env_config_for(algo: str, env_config: EnvConfig) -> EnvConfig:
    """The scenario in the action mode ``algo`` trains in (``registry.SB3_ACTION_MODES``): DQN is switched to
    discrete levels; SAC and DDPG need Box weights and refuse a discrete config."""
    mode = SB3_ACTION_MODES[algo]
    if mode is None or env_config.action_mode == mode:
        return env_config
    if algo == "dqn":
        return env_config.replace(action_mode=mode)
    raise ValueError(f"sb3 {algo} needs action_mode={mode!r} (Box weights), got {env_config.action_mode!r}")


def check_env_config(algo: str, env_config: EnvConfig) -> EnvConfig:
    """The scenario ``algo`` trains on (DQN: discrete levels); ValueError if ``algo`` cannot train on it."""
    _check_algo(algo)
    return _env_config_for(algo, env_config)


def allowed_hyperparams(algo: str) -> list[str]:
    """Names ``train_sb3(hyperparams=...)`` accepts for ``algo`` (SB3 constructor arguments + extras)."""
    _check_algo(algo)
    names = set(inspect.signature(_algo_class(algo).__init__).parameters) - set(_RESERVED)
    return sorted(names | set(EXTRA_HYPERPARAMS[algo]))


#: the run settings a training config's ``train:`` block may hold beside SB3's own arguments, with defaults
RUN_SETTINGS = {"num_envs": 16, "total_env_steps": 100_000, "max_wall_time_s": 840.0}
_UNIT = ("gamma", "gae_lambda", "tau", "exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
_POSITIVE = ("learning_rate", "clip_range", "max_grad_norm", "max_wall_time_s")
_AT_LEAST_1 = ("n_steps", "batch_size", "n_epochs", "buffer_size", "target_update_interval", "num_envs",
               "total_env_steps")
_NON_NEGATIVE = ("learning_starts", "vf_coef", "action_noise_sigma")


def _type_ok(value, ann) -> bool:
    """Whether a YAML value fits SB3's annotation (unions, int/float/bool/str, dict, tuple pairs)."""
    origin = typing.get_origin(ann)
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in typing.get_args(ann))
    if ann is type(None) or ann is None:
        return value is None
    if ann is bool:
        return isinstance(value, bool)
    if ann is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if ann is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ann is str:
        return isinstance(value, str)
    if ann is dict or origin is dict:
        return isinstance(value, dict)
    if origin is tuple:
        args = typing.get_args(ann)
        return isinstance(value, (list, tuple)) and len(value) == len(args) and all(
            _type_ok(v, a) for v, a in zip(value, args))
    return False  # callables, classes, action-noise objects: not expressible in a YAML config


def _describe(ann) -> str:
    """What a config may write for an SB3 annotation ("" if nothing: callables, classes, objects)."""
    origin = typing.get_origin(ann)
    if origin in (typing.Union, types.UnionType):
        parts = [_describe(a) for a in typing.get_args(ann)]
        text = " or ".join(p for p in parts if p)
        return f"{text} (other values only from Python)" if text and not all(parts) else text
    if ann is type(None):
        return "null"
    if origin is tuple:
        return "a pair [" + ", ".join(_describe(a) for a in typing.get_args(ann)) + "]"
    if origin is dict or ann is dict:
        return "a mapping"
    if ann in (bool, int, float, str):
        return {bool: "true/false", int: "an integer", float: "a number", str: "a string"}[ann]
    return ""


def check_hyperparams(algo: str, hyperparams: dict) -> None:
    """Check an SB3 training block before any training: names (``allowed_hyperparams`` plus
    ``RUN_SETTINGS``), each value's type against SB3's signature, and the usual ranges (discount
    factors in [0, 1], sizes >= 1, rates > 0). Raises ValueError naming the setting and what is allowed."""
    _check_algo(algo)
    allowed = allowed_hyperparams(algo)
    bad = sorted(set(hyperparams) - set(allowed) - set(RUN_SETTINGS))
    if bad:
        raise ValueError(f"unknown sb3 {algo} hyperparameter(s) {bad}; allowed: {', '.join(sorted(set(allowed) | set(RUN_SETTINGS)))}")
    params = inspect.signature(_algo_class(algo).__init__).parameters
    anns = {k: p.annotation for k, p in params.items()}
    anns.update(num_envs=int, total_env_steps=int, max_wall_time_s=float, action_noise_sigma=float)
    for k, v in hyperparams.items():
        ann = anns.get(k, inspect.Parameter.empty)
        if ann is not inspect.Parameter.empty and not _type_ok(v, ann):
            want = _describe(ann)
            raise ValueError(f"sb3 {algo} {k} must be {want or 'set in Python, not in a config'}, got {v!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if k in _UNIT and not 0.0 <= v <= 1.0:
            raise ValueError(f"sb3 {algo} {k} must be in [0, 1], got {v!r}")
        if k in _POSITIVE and not v > 0:
            raise ValueError(f"sb3 {algo} {k} must be > 0, got {v!r}")
        if k in _AT_LEAST_1 and not v >= 1:
            raise ValueError(f"sb3 {algo} {k} must be >= 1, got {v!r}")
        if k in _NON_NEGATIVE and not v >= 0:
            raise ValueError(f"sb3 {algo} {k} must be >= 0, got {v!r}")


def _default_hyperparams(algo: str, cfg: EnvConfig, num_envs: int, total_env_steps: int) -> dict:
    if algo == "ppo":
        return {"n_steps": 128, "batch_size": 64, "gamma": 0.95}
    if algo == "dqn":
        return {"buffer_size": max(1000, min(1_000_000, total_env_steps * cfg.n_uavs)), "gamma": 0.95}
    return {"buffer_size": max(1000, min(1_000_000, total_env_steps)), "gamma": 0.95}  # sac, ddpg


def train_sb3(algo: str, env_config: EnvConfig, *, num_envs: int = 16, total_env_steps: int = 100_000, seed: int = 0,
              run_dir="runs/sb3", hyperparams: Optional[dict] = None, max_wall_time_s: float = 840.0,
              tb_log: bool = True, verbose: int = 0, device: str = "cpu", progress: bool = False) -> Path:
    """Train an SB3 baseline; writes ``run_dir/sb3_<algo>.zip`` (the SB3 model) and ``run_dir/policy.pt``
    (a policy file for :func:`load_policy`), both atomically, and returns the policy path.

    ``algo``: ppo | sac | ddpg (centralised, on :class:`CentralisedVecEnv` with ``num_envs`` swarms) or
    dqn (SuperSuit parameter sharing, ``num_envs`` copies of the parallel env, discrete levels).
    ``hyperparams``: SB3 constructor arguments (see :func:`allowed_hyperparams`); defaults here:
    gamma 0.95 (as PPOConfig), PPO n_steps 128, replay buffers capped at the run's transitions, DDPG
    Gaussian action noise of std ``action_noise_sigma`` (0.1). TensorBoard logs in ``run_dir/tb``.
    ``progress``: a tqdm bar over the env-step budget.
    """
    _check_algo(algo)
    for k, v in dict(num_envs=num_envs, total_env_steps=total_env_steps).items():
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
    if not (isinstance(max_wall_time_s, (int, float)) and max_wall_time_s > 0):
        raise ValueError(f"max_wall_time_s must be a number > 0, got {max_wall_time_s!r}")
    hyperparams = dict(hyperparams or {})
    allowed = allowed_hyperparams(algo)
    bad = sorted(set(hyperparams) - set(allowed))
    if bad:
        raise ValueError(f"unknown sb3 {algo} hyperparameter(s) {bad}; allowed: {', '.join(allowed)}")
    check_hyperparams(algo, hyperparams)
    cfg = _env_config_for(algo, env_config)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    kw = _default_hyperparams(algo, cfg, num_envs, total_env_steps)
    kw.update(hyperparams)
    if algo == "ddpg":
        from stable_baselines3.common.noise import NormalActionNoise

        sigma = float(kw.pop("action_noise_sigma", 0.1))
        if kw.get("action_noise") is None and sigma > 0:
            kw["action_noise"] = NormalActionNoise(np.zeros(cfg.n_uavs), sigma * np.ones(cfg.n_uavs))
    tb_dir = None
    if tb_log:
        try:
            import tensorboard  # noqa: F401
            tb_dir = str(run_dir / "tb")
        except ImportError:
            import warnings

            warnings.warn("tensorboard is not installed: training without TensorBoard logs")
    env, slots = _build_env(algo, cfg, num_envs, seed)
    cls = _algo_class(algo)
    model = cls("MlpPolicy", env, seed=seed, device=device, tensorboard_log=tb_dir, verbose=verbose, **kw)
    if tb_dir is None:  # SB3's own logger set-up would leave an empty SB3-<date> folder in the temp directory
        from stable_baselines3.common.logger import HumanOutputFormat, Logger

        model.set_logger(Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose else []))
    cap = _CapCallback(total_env_steps, max_wall_time_s, slots, progress=progress, label=f"{algo} {cfg.n_uavs} UAVs",
                       n_levels=cfg.n_levels if cfg.action_mode == "discrete" else None)
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_env_steps * slots, callback=cap, tb_log_name=algo, progress_bar=False)
    wall = time.perf_counter() - t0
    env_steps = model.num_timesteps // slots
    env.close()
    if cap.rows:
        write_csv(run_dir / "progress.csv", cap.rows)

    buf = io.BytesIO()
    model.save(buf)
    zip_bytes = buf.getvalue()
    zip_name = f"sb3_{algo}.zip"
    atomic_write_bytes(run_dir / zip_name, zip_bytes)
    import stable_baselines3

    policy = SB3Policy(model, algo, n_agents=cfg.n_uavs, n_levels=cfg.n_levels, discrete=cfg.action_mode == "discrete",
                       zip_bytes=zip_bytes)
    meta = {"algo": algo, "env": cfg.to_dict(), "seed": seed, "num_envs": num_envs, "env_steps": int(env_steps),
            "sb3_timesteps": int(model.num_timesteps), "wall_time_s": wall,
            "finished": env_steps >= total_env_steps or wall >= max_wall_time_s,
            "stopped_by": cap.stopped_by or "total_timesteps", "hyperparams": {k: v for k, v in hyperparams.items()},
            "zip_name": zip_name, "sb3_version": stable_baselines3.__version__}
    path = run_dir / "policy.pt"
    save_policy(policy, path, meta)
    return path


# ---------------------------------------------------------------------- evaluation wrapper
class SB3Policy(Policy):
    """A trained SB3 model behind the evaluation interface (deterministic ``model.predict``).

    Centralised algorithms (ppo, sac, ddpg) map the global state [B, S] to all weights [B, N];
    ``dqn`` maps each UAV's local observation [D] to a level k, weight k / (n_levels - 1)
    (decentralised: shared parameters, own observation only). ``shared=True`` makes any model a
    parameter-shared per-UAV policy over local observations (a model trained through SuperSuit's
    agent slots, :func:`supersuit_vec_env`); the default is True for dqn only. Weights are always in
    [0, 1], so evaluate in the continuous action mode.
    """

    def __init__(self, model, algo: str, *, n_agents: int, n_levels: int = 11, discrete: bool = False,
                 zip_bytes: Optional[bytes] = None, shared: Optional[bool] = None):
        _check_algo(algo)
        self.model, self.algo = model, algo
        self.name = f"sb3_{algo}"
        self.decentralised = algo == "dqn" if shared is None else bool(shared)
        self.n_agents, self.n_levels, self.discrete = int(n_agents), int(n_levels), bool(discrete or algo == "dqn")
        self._zip = zip_bytes
        self.meta: dict = {}

    @classmethod
    def from_zip_bytes(cls, data: bytes, algo: str, *, n_agents: int, n_levels: int, discrete: bool, device="cpu"):
        _check_algo(algo)
        model = _algo_class(algo).load(io.BytesIO(data), device=device)
        return cls(model, algo, n_agents=n_agents, n_levels=n_levels, discrete=discrete, zip_bytes=data)

    def policy_file_data(self, meta: dict) -> dict:
        """The ``sb3`` body of a policy file (see ``policies.save_policy``): the model zip's bytes and shape."""
        return {"kind": "sb3", "algo": self.algo, "zip": self.zip_bytes(), "zip_name": meta.get("zip_name"),
                "n_agents": self.n_agents, "n_levels": self.n_levels, "discrete": self.discrete}

    def zip_bytes(self) -> bytes:
        if self._zip is None:
            buf = io.BytesIO()
            self.model.save(buf)
            self._zip = buf.getvalue()
        return self._zip

    def act(self, obs, state, core, starts):
        if self.decentralised:
            B, N, D = obs.shape
            x = obs.detach().cpu().numpy().astype(np.float32).reshape(B * N, D)
            out_shape, dev = (B, N), obs.device
        else:
            x = state.detach().cpu().numpy().astype(np.float32)
            out_shape, dev = (x.shape[0], self.n_agents), state.device
        a, _ = self.model.predict(x, deterministic=True)
        a = np.asarray(a, dtype=np.float64).reshape(out_shape)
        w = a / (self.n_levels - 1) if self.discrete else a
        dtype = core.dtype if core is not None else torch.float32
        return torch.as_tensor(np.clip(w, 0.0, 1.0), dtype=dtype, device=dev)


def load_sb3_policy(data: dict, device="cpu", deterministic: bool = True) -> SB3Policy:
    """The ``SB3Policy`` of an ``sb3`` policy-file dict (the loader ``policies.POLICY_LOADERS`` names);
    SB3 policies always act deterministically."""
    return SB3Policy.from_zip_bytes(data["zip"], data["algo"], n_agents=data["n_agents"], n_levels=data["n_levels"],
                                    discrete=data["discrete"], device=device)
