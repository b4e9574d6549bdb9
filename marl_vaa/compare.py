"""``marl-vaa compare``: train and evaluate every algorithm on a grid of scenarios and seeds, write a report.

    marl-vaa compare --config configs/experiments/paper.yaml [--out DIR] [--set key=value ...] [--plan]

Trains each learned algorithm once per swarm size (preset) and training seed, evaluates every
policy (learned and fixed) on every scenario (wind type x mean wind speed) on the same held-out
episodes, and writes ``report.md`` with tables and PNG figures into the output directory (default
``out/<experiment name>``). Work already done is reused, so an interrupted comparison resumes
where it stopped:

- a run (``<out>/runs/<algo>-<preset>-s<seed>``) is finished when its ``policy.pt`` has
  ``meta["finished"]`` true; an unfinished recurrent run with a checkpoint is resumed, any other
  unfinished run is trained again. A finished run whose saved config differs from what the
  experiment asks for is an error (delete it or use another ``--out``), never silently reused.
- an evaluation cell (policy x scenario) is a JSON file ``<out>/cells/<policy>/<scenario>-<hash>.json``
  written atomically; the hash covers the scenario's full EnvConfig, the episodes, the evaluation
  seed, the refined sampler and the policy file's bytes, so a changed setting re-evaluates.

Experiment YAML (every key is checked; unknown keys and bad values raise ValueError naming the key
and the allowed values)::

    name: paper                                   # output folder out/<name>; letters, digits, - _ .
    algos: [mappo, ppo_la, ppo, ddpg, sac, dqn]   # learned; each trained once per preset and seed
    fixed_policies: [static, phase_rule, oracle]  # non-learning, evaluated everywhere (once: no seed)
    presets: [paper-8, paper-16]
    seeds: [0, 1, 2]                              # training seeds
    torch_threads: 2                              # torch.set_num_threads for training and evaluation
    base_configs: configs                         # where configs/<algo>-<preset>.yaml live (default: the repo's)
    train_env:                                    # EnvConfig overrides for training (no 'preset')
      motion: hold
      reward: db
      wind: random
      wind_params: {types: [constant, shear, paper_turbulence, dryden, gust], speed_range: [2.0, 10.0]}
    train_budget:                                 # per-algorithm overrides of the base config's train block
      mappo: {max_wall_time_s: 150}
    eval:
      episodes: 20                                # held-out episodes per cell
      winds: [constant, shear, paper_turbulence, dryden, schedule]
      speeds: [3.0, 6.0, 9.0]                     # mean wind speed (m/s)
      refined_episodes: 3                         # episodes with refined / held-out M (last step); 0 = none
      seed: 1000003                               # evaluation seed (default evaluate.EVAL_SEED)
      wind_params: {dryden: {intensity: moderate}}   # per wind type; defaults below
      refined_sampler: {coarse_points: 4194304, top_k: 1024, rounds: 40}   # RefinedSampler arguments
      env: {}                                     # extra EnvConfig overrides for evaluation only
    generalisation:                               # optional
      wind: dryden                                # reference scenario (default: dryden if evaluated, else
      speed: 6.0                                  #   the first wind; the middle speed)
      cross_size: true                            # MAPPO trained on one preset run on the others
      cross_wind: [dryden, shear]                 # MAPPO trained on one wind type only, run on every wind;
                                                  #   or {winds: [...], presets: [...], seeds: [...]}
      noise: {position_noise: [0.0, 0.01, 0.02], wind_speed_noise: [0.0, 1.0]}
      noise_policies: [mappo, ppo_la, phase_rule]   # default: those of them in the experiment
    paper_values: {swarms: 20, seed: 2025}        # initial calibrated swarms for the paper comparison; 0 = skip

Training configs: ``<base_configs>/<algo>-<preset>.yaml`` gives the hyperparameters; its env is
replaced by ``{preset} + train_env`` (only the algorithm-bound env keys action_mode, n_levels and
info_oracle are kept from the base), ``seed`` and ``run_dir`` are set and ``train_budget[algo]`` is
merged into its train block. Evaluation env: the preset + ``train_env`` without its wind keys
(wind, wind_speed, wind_params) + ``eval.env`` + the scenario's wind, speed and wind parameters.
Default wind parameters: dryden ``{intensity: moderate}``; schedule ``{segments: [[0.0, constant],
[33.0, shear], [66.0, dryden, {intensity: moderate}]]}`` (times in s, a 100 s episode).

Metrics per cell (see ``evaluate.evaluate_policy``), aggregated over training seeds: each seed gives
the mean over the cell's episodes; tables show the mean and 95% CI over seeds (``mean_ci``). Where
there is a single seed (fixed policies always; learned ones with ``seeds: [s]``) the CI is over the
evaluation episodes instead, and the table marks it.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import hashlib
import json
import math
import os
import platform
import re
import sys
import time
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
import yaml

from .algos.policies import retarget
from .evaluate import EVAL_SEED, MIN_GAP_DB, evaluate_policy, mean_ci, reference_trace, resolve_policy
from .envs.render import offscreen_pyplot
from .runio import atomic_write_text, read_progress, write_json, write_yaml
from .train import ALGOS, RECURRENT_ALGOS, apply_sets, load_train_config, train

TOP_KEYS = ("name", "algos", "fixed_policies", "presets", "seeds", "torch_threads", "base_configs", "train_env",
            "train_budget", "eval", "generalisation", "paper_values")
REQUIRED_KEYS = ("name", "presets", "seeds", "eval")
EVAL_KEYS = ("episodes", "winds", "speeds", "refined_episodes", "seed", "wind_params", "refined_sampler", "env")
GEN_KEYS = ("wind", "speed", "cross_size", "cross_wind", "noise", "noise_policies")
CROSS_WIND_KEYS = ("winds", "presets", "seeds")
NOISE_KEYS = ("position_noise", "wind_speed_noise")
PAPER_KEYS = ("swarms", "seed")
WIND_KEYS = ("wind", "wind_speed", "wind_params")
ALGO_ENV_KEYS = ("action_mode", "n_levels", "info_oracle")  # kept from the base config's env
FIXED_POLICIES = ("static", "phase_rule", "oracle", "gradient_oracle")
CROSS_SIZE_ALGOS = ("mappo",)  # decentralised with an N-independent observation
CROSS_WIND_ALGO = "mappo"
DEFAULT_WIND_PARAMS = {
    "dryden": {"intensity": "moderate"},
    "schedule": {"segments": [[0.0, "constant"], [33.0, "shear"], [66.0, "dryden", {"intensity": "moderate"}]]},
}
METRICS = ("D_dB", "M_dB", "M_refined_dB", "M_heldout_dB", "reward", "recovery_fraction", "separation_violations",
           "latency_ms_per_decision")
METRIC_LABELS = {"D_dB": "D (dB)", "M_dB": "M train sampler (dB)", "M_refined_dB": "M refined (dB)",
                 "M_heldout_dB": "M held-out (dB)", "reward": "reward", "recovery_fraction": "recovery fraction",
                 "separation_violations": "separation violations / episode",
                 "latency_ms_per_decision": "latency (ms / decision)"}
PAPER_REPORTED = {8: {"D_dB": 8.25, "M_dB": -1.07}, 16: {"D_dB": 15.0, "M_dB": -3.5}}
LABELS = {"mappo": "MAPPO", "ppo_la": "PPO-LA", "ppo": "PPO", "ddpg": "DDPG", "sac": "SAC", "dqn": "DQN",
          "static": "static", "phase_rule": "phase_rule", "oracle": "oracle", "gradient_oracle": "gradient_oracle"}


# ====================================================================== experiment config
def _default_base_configs() -> Path:
    repo = Path(__file__).resolve().parent.parent / "configs"
    return repo if repo.is_dir() else Path("configs")


def _list(where: str, value, allowed=None, *, unique: bool = True, allow_empty: bool = False) -> list:
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{where} must be a list, got {value!r}" + (f"; allowed: {', '.join(map(str, allowed))}" if allowed else ""))
    value = list(value)
    if not value and not allow_empty:
        raise ValueError(f"{where} must not be empty" + (f"; allowed: {', '.join(map(str, allowed))}" if allowed else ""))
    if allowed is not None:
        bad = [v for v in value if v not in allowed]
        if bad:
            raise ValueError(f"unknown {where} {bad}; allowed: {', '.join(map(str, allowed))}")
    if unique and len(set(map(repr, value))) != len(value):
        raise ValueError(f"{where} has duplicates: {value!r}")
    return value


def _mapping(where: str, value, allowed_keys=None) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{where} must be a mapping, got {value!r}")
    if allowed_keys is not None:
        bad = sorted(set(value) - set(allowed_keys))
        if bad:
            raise ValueError(f"unknown {where} key(s) {bad}; allowed: {', '.join(allowed_keys)}")
    return dict(value)


def _int(where: str, value, lo: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < lo:
        raise ValueError(f"{where} must be an integer >= {lo}, got {value!r}")
    return value


def _numbers(where: str, value, lo: float = 0.0) -> list[float]:
    out = []
    for v in _list(where, value):
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= lo):
            raise ValueError(f"{where} must hold finite numbers >= {lo}, got {v!r}")
        out.append(float(v))
    return out


@dataclass(frozen=True)
class RunSpec:
    """One training run: algorithm, preset, seed and an optional single-wind variant (cross-wind)."""

    algo: str
    preset: str
    seed: int
    wind: Optional[str] = None  # None: the experiment's train_env wind; else trained on this wind type only

    @property
    def label(self) -> str:
        return f"{self.algo}-{self.preset}" + (f"-wind_{self.wind}" if self.wind else "") + f"-s{self.seed}"


@dataclass(frozen=True)
class Scenario:
    """One evaluation scenario."""

    preset: str
    wind: str
    speed: float
    position_noise: Optional[float] = None  # None: the train_env / eval.env value (default 0)
    wind_speed_noise: Optional[float] = None

    @property
    def label(self) -> str:
        s = f"{self.preset}_{self.wind}_v{self.speed:g}"
        if self.position_noise is not None:
            s += f"_pn{self.position_noise:g}"
        if self.wind_speed_noise is not None:
            s += f"_wn{self.wind_speed_noise:g}"
        return s


@dataclass
class Experiment:
    """A validated experiment (see the module docstring for the YAML schema)."""

    name: str
    algos: list
    fixed_policies: list
    presets: list
    seeds: list
    torch_threads: int
    base_configs: Path
    train_env: dict
    train_budget: dict
    episodes: int
    winds: list
    speeds: list
    refined_episodes: int
    eval_seed: int
    wind_params: dict
    refined_sampler: dict
    eval_env: dict
    ref_wind: str
    ref_speed: float
    cross_size: bool
    cross_wind: dict  # {} or {"winds": [...], "presets": [...], "seeds": [...]}
    noise: dict
    noise_policies: list
    paper_swarms: int
    paper_seed: int
    raw: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ training
    def base_config(self, algo: str, preset: str) -> dict:
        path = self.base_configs / f"{algo}-{preset}.yaml"
        if not path.is_file():
            raise ValueError(f"no base training config {path} for algo {algo!r} on preset {preset!r} "
                             f"(base_configs: {self.base_configs})")
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        if data.get("algo") != algo:
            raise ValueError(f"{path}: algo is {data.get('algo')!r}, expected {algo!r}")
        return data

    def train_config(self, spec: RunSpec, out: Path):
        base = self.base_config(spec.algo, spec.preset)
        base_env = base.get("env") or {}
        env = {"preset": spec.preset, **{k: base_env[k] for k in ALGO_ENV_KEYS if k in base_env},
               **copy.deepcopy(self.train_env)}
        if spec.wind is not None:
            env = self._single_wind_env(env, spec.wind)
        train_hp = {**(base.get("train") or {}), **copy.deepcopy(self.train_budget.get(spec.algo, {}))}
        data = {"algo": spec.algo, "seed": int(spec.seed), "run_dir": str(out / "runs" / spec.label), "env": env,
                "train": train_hp, "checkpoint_every": base.get("checkpoint_every", 10),
                "torch_threads": self.torch_threads}
        try:
            return load_train_config(data=data)
        except ValueError as e:
            raise ValueError(f"training config for {spec.label} (train_env / train_budget.{spec.algo} on "
                             f"{spec.algo}-{spec.preset}.yaml): {e}") from None

    def _single_wind_env(self, env: dict, wind: str) -> dict:
        env = dict(env)
        if env.get("wind") == "random":  # keep the per-episode speed randomisation, fix the type
            wp = dict(env.get("wind_params") or {})
            tp = dict(wp.get("type_params") or {})
            wp["types"] = [wind]
            if wind in tp:
                wp["type_params"] = {wind: tp[wind]}
            else:
                wp.pop("type_params", None)
            env["wind_params"] = wp
        else:
            env["wind"] = wind
            env["wind_params"] = self.wind_params_for(wind)
        return env

    def runs(self) -> list[RunSpec]:
        out = [RunSpec(a, p, s) for p in self.presets for a in self.algos for s in self.seeds]
        cw = self.cross_wind
        if cw:
            out += [RunSpec(CROSS_WIND_ALGO, p, s, w) for p in cw["presets"] for w in cw["winds"] for s in cw["seeds"]]
        return out

    # ------------------------------------------------------------------ evaluation
    def wind_params_for(self, wind: str) -> dict:
        return copy.deepcopy({**DEFAULT_WIND_PARAMS.get(wind, {}), **self.wind_params.get(wind, {})})

    def eval_env_config(self, sc: Scenario):
        from .config import load_env_config

        env = {k: v for k, v in copy.deepcopy(self.train_env).items() if k not in WIND_KEYS}
        env.update(copy.deepcopy(self.eval_env))
        env.update(wind=sc.wind, wind_speed=float(sc.speed), wind_params=self.wind_params_for(sc.wind))
        for k in NOISE_KEYS:
            if getattr(sc, k) is not None:
                env[k] = float(getattr(sc, k))
        return load_env_config(sc.preset, **env)

    def base_noise(self, key: str) -> float:
        return float({**self.train_env, **self.eval_env}.get(key, 0.0))

    def grid(self, preset: str) -> list[Scenario]:
        return [Scenario(preset, w, v) for w in self.winds for v in self.speeds]

    def ref_scenarios(self, preset: str) -> list[Scenario]:
        """Every evaluated wind at the reference speed (cross-size, cross-wind)."""
        return [Scenario(preset, w, self.ref_speed) for w in self.winds]

    def noise_scenarios(self, preset: str) -> list[Scenario]:
        """The reference scenario with each position_noise value, then each wind_speed_noise value (the other
        noise at its train_env / eval.env value); a value equal to that default is the plain reference scenario."""
        out = [Scenario(preset, self.ref_wind, self.ref_speed)]
        for k in NOISE_KEYS:
            for v in self.noise.get(k, []):
                v = None if v == self.base_noise(k) else float(v)
                out.append(Scenario(preset, self.ref_wind, self.ref_speed, **{k: v}))
        return list(dict.fromkeys(out))

    def refined(self):
        from .physics import RefinedSampler

        return RefinedSampler(**self.refined_sampler)


def load_experiment(path: Optional[str | Path] = None, sets: Optional[list[str]] = None,
                    data: Optional[dict] = None) -> Experiment:
    """Read an experiment YAML (or ``data``), apply ``--set key=value`` overrides (dotted keys), validate."""
    if data is None:
        if path is None:
            raise ValueError("an experiment config is required (--config configs/experiments/<name>.yaml)")
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ValueError(f"an experiment config must be a mapping of {', '.join(TOP_KEYS)}")
    return _validate(apply_sets(data, sets))


def _validate(data: dict) -> Experiment:
    from .config import FIELD_NAMES, load_env_config, preset_names
    from .physics import RefinedSampler
    from .wind import WIND_MODELS

    _mapping("experiment", data, TOP_KEYS)
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise ValueError(f"experiment config needs key(s) {missing}; allowed keys: {', '.join(TOP_KEYS)}")
    name = data["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ValueError(f"name must be a non-empty string of letters, digits, '-', '_', '.', got {name!r}")
    algos = _list("algos", data.get("algos", []), ALGOS, allow_empty=True)
    fixed = _list("fixed_policies", data.get("fixed_policies", []), FIXED_POLICIES, allow_empty=True)
    if not algos and not fixed:
        raise ValueError(f"algos and fixed_policies are both empty: nothing to compare; allowed algos: "
                         f"{', '.join(ALGOS)}; fixed_policies: {', '.join(FIXED_POLICIES)}")
    presets = _list("presets", data["presets"], preset_names())
    seeds = _list("seeds", data["seeds"])
    for s in seeds:
        _int("seeds[]", s, 0)
    threads = _int("torch_threads", data.get("torch_threads", 2), 1)
    base_configs = Path(data.get("base_configs") or _default_base_configs())

    train_env = _mapping("train_env", data.get("train_env"), [f for f in FIELD_NAMES])
    if "preset" in (data.get("train_env") or {}):
        raise ValueError("train_env must not set 'preset': the presets key gives the swarm sizes")
    for p in presets:
        try:
            load_env_config(p, **copy.deepcopy(train_env))
        except ValueError as e:
            raise ValueError(f"train_env on {p}: {e}") from None
    budget = _mapping("train_budget", data.get("train_budget"), ALGOS)
    for a, v in budget.items():
        budget[a] = _mapping(f"train_budget.{a}", v)
        if a not in algos and a != CROSS_WIND_ALGO:
            raise ValueError(f"train_budget.{a}: {a} is not in algos {algos}")

    ev = _mapping("eval", data["eval"], EVAL_KEYS)
    episodes = _int("eval.episodes", ev.get("episodes", 20), 1)
    winds = _list("eval.winds", ev.get("winds", ["dryden"]), sorted(WIND_MODELS))
    speeds = _numbers("eval.speeds", ev.get("speeds", [5.0]))
    refined_episodes = min(_int("eval.refined_episodes", ev.get("refined_episodes", 3), 0), episodes)
    eval_seed = _int("eval.seed", ev.get("seed", EVAL_SEED), 0)
    wind_params = _mapping("eval.wind_params", ev.get("wind_params"), sorted(WIND_MODELS))
    for w, v in wind_params.items():
        wind_params[w] = _mapping(f"eval.wind_params.{w}", v)
    rs_fields = [f.name for f in dataclasses.fields(RefinedSampler)]
    refined_sampler = _mapping("eval.refined_sampler", ev.get("refined_sampler"), rs_fields)
    try:
        RefinedSampler(**refined_sampler)
    except (TypeError, ValueError) as e:
        raise ValueError(f"eval.refined_sampler: {e}") from None
    eval_env = _mapping("eval.env", ev.get("env"), [f for f in FIELD_NAMES if f not in WIND_KEYS])

    gen = _mapping("generalisation", data.get("generalisation"), GEN_KEYS)
    ref_wind = gen.get("wind", "dryden" if "dryden" in winds else winds[0])
    if ref_wind not in winds:
        raise ValueError(f"generalisation.wind {ref_wind!r} must be one of eval.winds; allowed: {', '.join(winds)}")
    ref_speed = gen.get("speed", sorted(speeds)[(len(speeds) - 1) // 2])
    if not isinstance(ref_speed, (int, float)) or float(ref_speed) not in speeds:
        raise ValueError(f"generalisation.speed {ref_speed!r} must be one of eval.speeds; allowed: "
                         f"{', '.join(f'{v:g}' for v in speeds)}")
    ref_speed = float(ref_speed)
    cross_size = gen.get("cross_size", False)
    if not isinstance(cross_size, bool):
        raise ValueError(f"generalisation.cross_size must be true or false, got {cross_size!r}")
    if cross_size:
        if len(presets) < 2:
            raise ValueError(f"generalisation.cross_size needs at least two presets, got {presets}")
        if CROSS_WIND_ALGO not in algos:
            raise ValueError(f"generalisation.cross_size needs {CROSS_WIND_ALGO} in algos, got {algos}")
        if train_env.get("agent_id") or eval_env.get("agent_id"):
            raise ValueError("generalisation.cross_size needs agent_id false (the one-hot id fixes N)")
    cw = gen.get("cross_wind")
    basic_winds = sorted(set(WIND_MODELS) - {"random", "random_schedule", "schedule"})
    if cw in (None, [], {}):
        cross_wind = {}
    else:
        if isinstance(cw, list):
            cw = {"winds": cw}
        cw = _mapping("generalisation.cross_wind", cw, CROSS_WIND_KEYS)
        cross_wind = {"winds": _list("generalisation.cross_wind.winds", cw.get("winds"), basic_winds),
                      "presets": _list("generalisation.cross_wind.presets", cw.get("presets", presets), presets),
                      "seeds": _list("generalisation.cross_wind.seeds", cw.get("seeds", seeds), seeds)}
        if CROSS_WIND_ALGO not in algos:
            raise ValueError(f"generalisation.cross_wind needs {CROSS_WIND_ALGO} in algos, got {algos}")
    noise = _mapping("generalisation.noise", gen.get("noise"), NOISE_KEYS)
    for k, v in noise.items():
        noise[k] = _numbers(f"generalisation.noise.{k}", v)
    default_np = [p for p in ("mappo", "ppo_la", "phase_rule") if p in algos + fixed]
    noise_policies = _list("generalisation.noise_policies", gen.get("noise_policies", default_np), algos + fixed,
                           allow_empty=True)

    pv = _mapping("paper_values", data.get("paper_values"), PAPER_KEYS)
    paper_swarms = _int("paper_values.swarms", pv.get("swarms", 20), 0)
    paper_seed = _int("paper_values.seed", pv.get("seed", 2025), 0)

    exp = Experiment(name=name, algos=algos, fixed_policies=fixed, presets=presets, seeds=seeds, torch_threads=threads,
                     base_configs=base_configs, train_env=train_env, train_budget=budget, episodes=episodes,
                     winds=winds, speeds=speeds, refined_episodes=refined_episodes, eval_seed=eval_seed,
                     wind_params=wind_params, refined_sampler=refined_sampler, eval_env=eval_env, ref_wind=ref_wind,
                     ref_speed=ref_speed, cross_size=cross_size, cross_wind=cross_wind, noise=noise,
                     noise_policies=noise_policies, paper_swarms=paper_swarms, paper_seed=paper_seed, raw=data)
    # build every env and training config now: a bad value fails before hours of training
    for p in presets:
        for sc in exp.grid(p) + exp.noise_scenarios(p):
            try:
                exp.eval_env_config(sc)
            except ValueError as e:
                raise ValueError(f"evaluation scenario {sc.label} (eval.env / eval.wind_params.{sc.wind}): {e}") from None
    for spec in exp.runs():
        exp.train_config(spec, Path("out") / name)
    return exp


# ====================================================================== training
def _plain_yaml(x):
    return json.loads(json.dumps(yaml.safe_load(yaml.safe_dump(x)), sort_keys=True, default=str))


def run_meta(run_dir: Path) -> dict:
    """The meta data saved with ``run_dir/policy.pt`` ({} when there is no readable policy file)."""
    p = Path(run_dir) / "policy.pt"
    if not p.is_file():
        return {}
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception:  # a corrupt file is an unfinished run
        return {}
    return data.get("meta", {}) if isinstance(data, dict) else {}


def run_finished(run_dir: Path) -> bool:
    """True when ``run_dir/policy.pt`` exists and its meta says the training finished."""
    return bool(run_meta(run_dir).get("finished"))


def _config_diff(run_dir: Path, tc) -> list[str]:
    """Keys (dotted) where the run's saved config.yaml differs from ``tc``; [] if equal or no saved config."""
    p = run_dir / "config.yaml"
    if not p.is_file():
        return []
    saved = yaml.safe_load(p.read_text()) or {}
    want = tc.to_dict()
    diffs = []
    for k in ("algo", "seed", "env", "train"):
        a, b = _plain_yaml(saved.get(k)), _plain_yaml(want.get(k))
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += [f"{k}.{kk}" for kk in sorted(set(a) | set(b)) if a.get(kk) != b.get(kk)]
        else:
            diffs.append(k)
    return diffs


def ensure_trained(exp: Experiment, spec: RunSpec, out: Path, log=print) -> Path:
    """Train ``spec`` unless its run directory already holds a finished run; returns the run directory."""
    tc = exp.train_config(spec, out)
    run_dir = Path(tc.run_dir)
    diff = _config_diff(run_dir, tc)
    if run_finished(run_dir):
        if diff:
            raise ValueError(f"{run_dir} holds a finished run trained with a different config (differs in "
                             f"{', '.join(diff)}); delete it or use another --out")
        log(f"[train] {spec.label}: finished run reused")
        return run_dir
    t0 = time.perf_counter()
    ckpt = run_dir / "checkpoints" / "latest.pt"
    if spec.algo in RECURRENT_ALGOS and ckpt.is_file() and not diff:
        log(f"[train] {spec.label}: resuming from {ckpt}")
        train(tc, resume_dir=run_dir, progress=False)
    else:
        log(f"[train] {spec.label}: training ({', '.join(f'{k}={v}' for k, v in exp.train_budget.get(spec.algo, {}).items())})")
        train(tc, progress=False, overwrite=True)  # an unfinished or stale run of this cell: start again
    log(f"[train] {spec.label}: done in {time.perf_counter() - t0:.0f} s")
    return run_dir


# ====================================================================== evaluation cells
def _sha1_file(path: Path) -> str:
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _digest(key: dict) -> str:
    """Short content hash of a cache key (JSON, sorted keys): part of a cached file's name."""
    return hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:10]


def _read_cached(path: Path) -> Optional[dict]:
    """The JSON at ``path``, or None when it is missing or unreadable (writes are atomic, so a corrupt
    file is one from elsewhere; it is recomputed and replaced)."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


class Evaluator:
    """Evaluates (policy, scenario) cells, caching each as JSON under ``<out>/cells``."""

    def __init__(self, exp: Experiment, out: Path, log=print):
        self.exp, self.out, self.log = exp, out, log
        self._policies: dict = {}
        self._fingerprints: dict = {}
        self._memo: dict = {}  # path -> cell, so a cell used by several tables is read once
        self.evaluated = 0
        self.reused = 0
        self.eval_seconds = 0.0

    def policy_label(self, source: str | RunSpec, target_preset: Optional[str] = None) -> str:
        base = source if isinstance(source, str) else source.label
        return base + (f"@{target_preset}" if target_preset else "")

    def _fingerprint(self, source) -> str:
        if isinstance(source, str):
            return source
        if source not in self._fingerprints:
            self._fingerprints[source] = _sha1_file(self.out / "runs" / source.label / "policy.pt")
        return self._fingerprints[source]

    def _policy(self, source, n_uavs: Optional[int]):
        key = (source, n_uavs)
        if key not in self._policies:
            if isinstance(source, str):
                pol = resolve_policy(source)
            else:
                pol = resolve_policy(str(self.out / "runs" / source.label))
                if n_uavs is not None:
                    pol = retarget(pol, n_uavs)
            self._policies[key] = pol
        return self._policies[key]

    def reference(self, sc: Scenario) -> dict:
        """The scenario's per-step oracle and static directivity (evaluate.reference_trace), solved once per
        scenario and shared by every policy's cell; cached under ``<out>/cells/_reference``."""
        exp = self.exp
        cfg = exp.eval_env_config(sc)
        key = {"env": cfg.to_dict(), "episodes": exp.episodes, "seed": exp.eval_seed}
        path = self.out / "cells" / "_reference" / f"{sc.label}-{_digest(key)}.json"
        if path in self._memo:
            return self._memo[path]
        data = _read_cached(path)
        if data is None:
            t0 = time.perf_counter()
            data = reference_trace(cfg, episodes=exp.episodes, seed=exp.eval_seed)
            self.eval_seconds += time.perf_counter() - t0
            write_json(path, data)
        self._memo[path] = data
        return data

    def cell(self, source, sc: Scenario) -> dict:
        """{"summary": ..., "episodes": [...]} of ``source`` (fixed name or RunSpec) on ``sc``."""
        exp = self.exp
        cfg = exp.eval_env_config(sc)
        cross = (not isinstance(source, str)) and source.preset != sc.preset
        key = {"env": cfg.to_dict(), "episodes": exp.episodes, "seed": exp.eval_seed,
               "refined_episodes": exp.refined_episodes, "refined_sampler": exp.refined().describe(),
               "policy": self._fingerprint(source), "n_uavs": cfg.n_uavs if cross else None}
        label = self.policy_label(source, sc.preset if cross else None)
        path = self.out / "cells" / label / f"{sc.label}-{_digest(key)}.json"
        if path in self._memo:
            return self._memo[path]
        data = _read_cached(path)
        if data is not None:
            self.reused += 1
            self._memo[path] = data
            return data
        pol = self._policy(source, cfg.n_uavs if cross else None)
        ref = self.reference(sc)
        t0 = time.perf_counter()
        kw = {"refined_steps": []} if exp.refined_episodes == 0 else {"refined_episodes": exp.refined_episodes,
                                                                       "refined_sampler": exp.refined()}
        res = evaluate_policy(pol, cfg, episodes=exp.episodes, seed=exp.eval_seed, keep_steps=False,
                              reference=ref, **kw)
        dt = time.perf_counter() - t0
        self.eval_seconds += dt
        self.evaluated += 1
        data = {"policy": label, "scenario": dataclasses.asdict(sc), "key": key, "eval_seconds": dt,
                "summary": res["summary"], "episodes": res["episodes"]}
        write_json(path, data)
        s = res["summary"]
        self.log(f"[eval] {label} on {sc.label}: D {s['D_dB']:.2f} dB, M {s['M_dB']:.2f} dB, "
                 f"reward {s['reward']:.2f} ({dt:.1f} s)")
        self._memo[path] = json.loads(json.dumps(data, default=float))
        return self._memo[path]


# ====================================================================== aggregation
@dataclass
class Agg:
    mean: float
    ci: float
    n_seeds: int
    basis: str  # "seeds" or "episodes"




def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(float(v))


def _cell_value(cell: dict, key: str) -> float:
    # the stored recovery fraction is the ratio of the cell's mean dB values (evaluate.recovery_fraction),
    # not the mean of per-episode ratios
    v = cell["summary"].get(key)
    return float(v) if _finite(v) else float("nan")


def _episode_values(cell: dict, key: str) -> list[float]:
    if key == "latency_ms_per_decision":
        return [_cell_value(cell, key)]
    vals = [e.get(key) for e in cell["episodes"]]
    return [float(v) for v in vals if _finite(v)]


def aggregate(cells_by_seed: dict, key: str) -> Agg:
    """Mean and 95% CI of metric ``key`` over training seeds (each seed: the mean over its cells of the cell's
    episode mean); with one seed, over the pooled evaluation episodes of its cells. The recovery fraction of
    a cell is (D - D_static) / (D_oracle - D_static) of its mean dB values, left out (nan) where the oracle
    gains less than MIN_GAP_DB over static (there is nothing to recover and the ratio is noise)."""
    per_seed, pooled = [], []
    for cells in cells_by_seed.values():
        vals = [v for v in (_cell_value(c, key) for c in cells) if math.isfinite(v)]
        if not vals:
            continue
        per_seed.append(float(np.mean(vals)))
        for c in cells:
            pooled += _episode_values(c, key)
    if not per_seed:
        return Agg(float("nan"), float("nan"), 0, "none")
    if len(per_seed) >= 2:
        m, ci = mean_ci(per_seed)
        return Agg(m, ci, len(per_seed), "seeds")
    m, ci = mean_ci(pooled)
    return Agg(m, ci, 1, "episodes")


def fmt(a: Agg, digits: int = 2) -> str:
    if a.n_seeds == 0 or not math.isfinite(a.mean):
        return "n/a"
    s = f"{a.mean:.{digits}f}"
    if math.isfinite(a.ci):
        s += f" ± {a.ci:.{digits}f}"
    return s + ("†" if a.basis == "episodes" else "")


# ====================================================================== the paper's values
def paper_values(exp: Experiment, preset: str, out: Path, log=print) -> Optional[dict]:
    """D and M of ``exp.paper_swarms`` initial calibrated swarms (t = 0 optimum) of ``preset``, measured the
    paper's way (upper-hemisphere D, 1-degree grid M) and exactly (sphere D, refined M). Cached as JSON."""
    if exp.paper_swarms == 0:
        return None
    from .config import load_env_config
    from .core import SwarmCore
    from .physics import GridSampler, directivity, make_sampler, max_sidelobe_level

    cfg = load_env_config(preset, dtype="float64", info_oracle=False)
    rs = exp.refined()
    key = {"env": cfg.to_dict(), "swarms": exp.paper_swarms, "seed": exp.paper_seed, "refined": rs.describe(),
           "version": 2}
    path = out / "cells" / "paper_values" / f"{preset}-{_digest(key)}.json"
    cached = _read_cached(path)
    if cached is not None:
        return cached
    t0 = time.perf_counter()
    core = SwarmCore(cfg, n_envs=exp.paper_swarms, seed=exp.paper_seed)
    core.reset()
    c, u0 = core.bs_direction(core.positions)
    rel = core.positions - c.unsqueeze(1)
    a = torch.polar(core.init_weights, core.phases)
    db = lambda x: (10 * torch.log10(x.clamp_min(1e-30))).tolist()
    vals = {
        "D_sphere_dB": db(directivity(rel, a, u0, cfg.wavelength, domain="sphere")),
        "D_hemisphere_dB": db(directivity(rel, a, u0, cfg.wavelength, domain="upper_hemisphere")),
        "M_grid1_dB": max_sidelobe_level(rel, a, u0, cfg.wavelength, sampler=GridSampler(1.0)).tolist(),
        "M_train_sampler_dB": max_sidelobe_level(rel, a, u0, cfg.wavelength,
                                                 sampler=make_sampler(cfg.sampler, **cfg.sampler_params)).tolist(),
        "M_refined_dB": max_sidelobe_level(rel, a, u0, cfg.wavelength, sampler=rs).tolist(),
    }
    data = {"preset": preset, "n_uavs": cfg.n_uavs, "key": key, "values": vals,
            "train_sampler": make_sampler(cfg.sampler, **cfg.sampler_params).describe(), "seconds": time.perf_counter() - t0}
    write_json(path, data)
    log(f"[paper] {preset}: {exp.paper_swarms} swarms measured in {data['seconds']:.0f} s")
    return data


# ====================================================================== figures
def _colours(names):
    plt = offscreen_pyplot()
    cmap = plt.get_cmap("tab10")
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def fig_training_curves(exp: Experiment, out: Path, preset: str, path: Path) -> bool:
    plt = offscreen_pyplot()
    col = _colours(exp.algos)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), dpi=90)
    drawn = False
    for algo in exp.algos:
        for i, s in enumerate(exp.seeds):
            rows = read_progress(out / "runs" / RunSpec(algo, preset, s).label)
            if not rows:
                continue
            x = [r.get("env_steps", float("nan")) for r in rows]
            for ax, k in zip(axes, ("reward_mean", "D_dB", "M_dB")):
                ax.plot(x, [r.get(k, float("nan")) for r in rows], color=col[algo], alpha=0.85, lw=1.2,
                        label=LABELS[algo] if i == 0 else None)
            drawn = True
    for ax, k in zip(axes, ("reward (training-time mean per step)", "D (dB)", "M, training sampler (dB)")):
        ax.set_xlabel("env steps")
        ax.set_ylabel(k)
        ax.grid(alpha=0.3)
    if drawn:
        axes[0].legend(fontsize=8)
    fig.suptitle(f"Training curves, {preset} ({len(exp.seeds)} seed(s) per algorithm, one line each); "
                 "training-time (stochastic) actions on the training wind")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return drawn


def fig_d_vs_m(rows: dict, policies: list, winds: list, preset: str, path: Path) -> None:
    """rows[(policy, wind)] = {metric: Agg}."""
    plt = offscreen_pyplot()
    col = _colours(policies)
    markers = "osD^v<>ph*"
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), dpi=90)
    for ax, mk in zip(axes, ("M_dB", "M_refined_dB")):
        for p in policies:
            for j, w in enumerate(winds):
                a = rows.get((p, w))
                if not a or not math.isfinite(a["D_dB"].mean) or not math.isfinite(a[mk].mean):
                    continue
                ax.scatter(a[mk].mean, a["D_dB"].mean, color=col[p], marker=markers[j % len(markers)], s=45)
        ax.set_xlabel({"M_dB": "M, training sampler (dB)", "M_refined_dB": "M, refined sampler (dB)"}[mk])
        ax.set_ylabel("D (dB)")
        ax.grid(alpha=0.3)
    from matplotlib.lines import Line2D

    h = [Line2D([], [], color=col[p], marker="o", ls="", label=LABELS.get(p, p)) for p in policies]
    h += [Line2D([], [], color="grey", marker=markers[j % len(markers)], ls="", label=w) for j, w in enumerate(winds)]
    axes[1].legend(handles=h, fontsize=8, loc="best", ncol=2)
    fig.suptitle(f"D against M per policy (colour) and wind type (marker), {preset}; mean over speeds and seeds; "
                 "upper left is better")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig_speed(rows: dict, policies: list, winds: list, speeds: list, preset: str, path: Path) -> None:
    """rows[(policy, wind, speed)] = {metric: Agg}."""
    plt = offscreen_pyplot()
    col = _colours(policies)
    fig, axes = plt.subplots(2, len(winds), figsize=(3.6 * len(winds) + 1, 6.5), dpi=90, squeeze=False)
    for j, w in enumerate(winds):
        for i, mk in enumerate(("D_dB", "M_dB")):
            ax = axes[i, j]
            for p in policies:
                m = [rows[(p, w, v)][mk].mean if (p, w, v) in rows else float("nan") for v in speeds]
                e = [rows[(p, w, v)][mk].ci if (p, w, v) in rows else float("nan") for v in speeds]
                e = [x if math.isfinite(x) else 0.0 for x in e]
                ax.errorbar(speeds, m, yerr=e, color=col[p], marker="o", ms=3, capsize=2, lw=1.2,
                            label=LABELS.get(p, p))
            ax.set_title(w if i == 0 else "")
            ax.set_xlabel("mean wind speed (m/s)")
            ax.set_ylabel("D (dB)" if mk == "D_dB" else "M, training sampler (dB)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"D and M against wind speed, {preset} (error bars: 95% CI, over seeds where there are several)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


@torch.no_grad()
def episode_trace(policy, cfg, seed: int) -> dict:
    """One episode (env 0 of a 1-env vector env): positions [T+1, N, 3], D per step, and beam windows
    before the wind (t = 0, calibrated weights), degraded (static weights) and with ``policy`` at the last step."""
    from .config import load_env_config
    from .envs.render import beam_window
    from .envs.vector import SwarmVectorEnv
    from .physics import directivity

    cfg = load_env_config(cfg, info_oracle=False, action_mode="continuous")
    T = cfg.max_cycles
    venv = SwarmVectorEnv(cfg, num_envs=1, seed=seed)
    obs, state, _ = venv.reset(seed=seed)
    core = venv.core

    def d_db(w):
        c, u0 = core.bs_direction(core.positions)
        rel = (core.positions - c.unsqueeze(1)).double()
        d = directivity(rel, torch.polar(w.double().unsqueeze(0), core.phases.double()), u0.double(), cfg.wavelength)
        return float(10 * torch.log10(d.clamp_min(1e-3))[0])

    out = {"t": [], "positions": [core.positions[0].cpu().clone().numpy()], "u0": [], "D_dB": []}
    off, before = beam_window(core, 0, weights=core.init_weights[0])
    out["offsets"], out["before"], out["before_D"] = off, before, d_db(core.init_weights[0])
    policy.reset(1, device=core.device)
    starts = torch.ones(1, device=core.device)
    for t in range(T):
        w = policy.act(obs, state, core, starts).to(core.dtype)
        out["u0"].append(core.bs_direction(core.positions)[1][0].cpu().numpy())
        if t == T - 1:
            out["degraded"] = beam_window(core, 0, weights=core.init_weights[0])[1]
            out["degraded_D"] = d_db(core.init_weights[0])
            out["after"] = beam_window(core, 0, weights=w[0])[1]
            out["after_D"] = d_db(w[0])
            out["beam_t"] = float(core.t[0])
        obs, state, r, term, trunc, info = venv.step(w)
        out["t"].append((t + 1) * cfg.dt)
        out["D_dB"].append(float(info["D_dB"][0]))
        if t < T - 1:
            out["positions"].append(core.positions[0].cpu().clone().numpy())
    out["positions"] = np.stack(out["positions"])
    return out


def fig_beam(traces: dict, cfg, preset: str, path: Path) -> None:
    """traces[label] = episode_trace(...) of the same episode for several policies (the first is used for
    'before' and 'degraded')."""
    plt = offscreen_pyplot()
    first = next(iter(traces.values()))
    panels = [("before the wind (t = 0, calibrated weights)", first["before"], first["before_D"]),
              (f"degraded: static weights, t = {first['beam_t']:.1f} s", first["degraded"], first["degraded_D"])]
    for label, tr in traces.items():
        if label != "static":
            panels.append((f"recovered by {label}, t = {tr['beam_t']:.1f} s", tr["after"], tr["after_D"]))
    off = first["offsets"] * 1e3
    fig, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels), 4.2), dpi=90, squeeze=False)
    im = None
    for ax, (title, pat, d) in zip(axes[0], panels):
        im = ax.imshow(np.asarray(pat).T, origin="lower", extent=[off[0], off[-1], off[0], off[-1]], vmin=-30, vmax=0,
                       cmap="magma")
        ax.plot([0], [0], "c+", ms=12)
        ax.set_title(f"{title}\nD = {d:.2f} dB", fontsize=9)
        ax.set_xlabel("offset from BS direction (mrad)")
    axes[0, 0].set_ylabel("offset (mrad)")
    fig.colorbar(im, ax=axes[0].tolist(), fraction=0.02, label="power (dB rel. coherent sum of the weights)")
    fig.suptitle(f"Beam around the base station (cyan +), {preset}, {cfg.wind} wind at {cfg.wind_speed:g} m/s, "
                 f"one evaluation episode", fontsize=10)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def fig_displacement(trace: dict, cfg, preset: str, path: Path) -> None:
    plt = offscreen_pyplot()
    pos = trace["positions"]  # [T, N, 3]
    t = np.arange(pos.shape[0]) * cfg.dt
    disp = pos - pos[0:1]
    u0 = np.stack(trace["u0"])[: pos.shape[0]]  # u0[t] and positions[t]: both at step t
    along = np.einsum("tnc,tc->tn", disp - disp.mean(1, keepdims=True), u0)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), dpi=90)
    for i in range(pos.shape[1]):
        axes[0].plot(t, np.linalg.norm(disp[:, i], axis=-1), lw=0.9)
        axes[2].plot(t, along[:, i] / cfg.wavelength, lw=0.9)
    for c, name in enumerate("xyz"):
        axes[1].plot(t, disp.mean(1)[:, c], label=f"centroid d{name}")
    axes[0].set_ylabel("|r_i(t) - r_i(0)| (m)")
    axes[0].set_title("each UAV's displacement from its start")
    axes[1].set_ylabel("m")
    axes[1].set_title("common displacement (centroid)")
    axes[1].legend(fontsize=8)
    axes[2].set_ylabel("wavelengths")
    axes[2].set_title("relative displacement along the BS direction\n(what sets the phase error: 1 = 2 pi)")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Swarm displacement over one episode, {preset}, {cfg.wind} wind at {cfg.wind_speed:g} m/s, "
                 f"motion {cfg.motion}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ====================================================================== the whole comparison
class Comparison:
    def __init__(self, exp: Experiment, out: Path, log=print):
        self.exp, self.out, self.log = exp, Path(out), log
        self.ev = Evaluator(exp, self.out, log)

    # sources of a policy name: fixed -> [name]; learned -> RunSpec per seed (main runs)
    def sources(self, name: str, preset: str) -> dict:
        if name in self.exp.fixed_policies or name in FIXED_POLICIES:
            return {None: name}
        return {s: RunSpec(name, preset, s) for s in self.exp.seeds}

    def policies(self) -> list[str]:
        return list(self.exp.algos) + list(self.exp.fixed_policies)

    def agg(self, sources: dict, scenarios: list[Scenario]) -> dict:
        cells = {seed: [self.ev.cell(src, sc) for sc in scenarios] for seed, src in sources.items()}
        return {k: aggregate(cells, k) for k in METRICS}

    def run(self, only_presets: Optional[list[str]] = None) -> Optional[Path]:
        """Train, evaluate and write the report; returns its path. With ``only_presets``, a partial run
        for one worker: the training runs, main-grid cells, noise and cross-wind cells and paper values of
        those presets only, and no report (a later run without it reuses all of that and writes the
        report). Workers on disjoint presets can share ``out`` at the same time: every file is written
        atomically and each run or cell belongs to one preset."""
        exp, out = self.exp, self.out
        if only_presets is not None:
            bad = [p for p in only_presets if p not in exp.presets]
            if bad:
                raise ValueError(f"--presets {', '.join(bad)} not in the experiment's presets {exp.presets}")
        t_start = time.perf_counter()
        out.mkdir(parents=True, exist_ok=True)
        write_yaml(out / "experiment.yaml", exp.raw)
        torch.set_num_threads(exp.torch_threads)
        runs = exp.runs()
        if only_presets is not None:
            runs = [r for r in runs if r.preset in only_presets]
        self.log(f"[compare] {exp.name}: {len(runs)} training runs, presets {exp.presets}, seeds {exp.seeds}")
        t0 = time.perf_counter()
        for spec in runs:
            ensure_trained(exp, spec, out, self.log)
            torch.set_num_threads(exp.torch_threads)
        self.train_seconds = time.perf_counter() - t0
        if only_presets is not None:
            for p in only_presets:
                self.evaluate_cells(p)
            self.log(f"[compare] partial run for {', '.join(only_presets)} done ({self.ev.evaluated} cells "
                     f"evaluated, {self.ev.reused} reused; {time.perf_counter() - t_start:.0f} s); run again "
                     "without --presets to write the report")
            return None
        res = {p: self.evaluate_preset(p) for p in exp.presets}
        gen = self.generalisation()
        paper = {p: paper_values(exp, p, out, self.log) for p in exp.presets}
        self.wall_seconds = time.perf_counter() - t_start
        report = self.write_report(res, gen, paper)
        self.log(f"[compare] wrote {report} ({self.ev.evaluated} cells evaluated, {self.ev.reused} reused; "
                 f"{self.wall_seconds:.0f} s)")
        return report

    # ------------------------------------------------------------------ per preset
    def evaluate_cells(self, preset: str) -> None:
        """Evaluate (or find cached) every cell of ``preset`` that needs no other preset's runs."""
        exp = self.exp
        for p in self.policies():
            self.agg(self.sources(p, preset), exp.grid(preset))
        if exp.noise and exp.noise_policies:
            for name in exp.noise_policies:
                self.agg(self.sources(name, preset), exp.noise_scenarios(preset))
        cw = exp.cross_wind
        if cw and preset in cw["presets"]:
            for tw in [None] + list(cw["winds"]):
                self.agg({s: RunSpec(CROSS_WIND_ALGO, preset, s, tw) for s in cw["seeds"]}, exp.ref_scenarios(preset))
        paper_values(exp, preset, self.out, self.log)

    def evaluate_preset(self, preset: str) -> dict:
        exp = self.exp
        pols = self.policies()
        by_wind, by_ws, overall = {}, {}, {}
        for p in pols:
            src = self.sources(p, preset)
            for w in exp.winds:
                for v in exp.speeds:
                    by_ws[(p, w, v)] = self.agg(src, [Scenario(preset, w, v)])
                by_wind[(p, w)] = self.agg(src, [Scenario(preset, w, v) for v in exp.speeds])
            overall[p] = self.agg(src, exp.grid(preset))
        figs = {}
        fig_dir = self.out / "figures"
        fig_dir.mkdir(parents=True, exist_ok=True)
        if exp.algos:
            f = fig_dir / f"training_curves_{preset}.png"
            if fig_training_curves(exp, self.out, preset, f):
                figs["training"] = f
        f = fig_dir / f"d_vs_m_{preset}.png"
        fig_d_vs_m(by_wind, pols, exp.winds, preset, f)
        figs["d_vs_m"] = f
        f = fig_dir / f"speed_{preset}.png"
        fig_speed(by_ws, pols, exp.winds, exp.speeds, preset, f)
        figs["speed"] = f
        figs.update(self.episode_figures(preset, overall))
        return {"by_wind": by_wind, "by_ws": by_ws, "overall": overall, "figs": figs}

    def episode_figures(self, preset: str, overall: dict) -> dict:
        exp = self.exp
        sc = Scenario(preset, exp.ref_wind, exp.ref_speed)
        cfg = exp.eval_env_config(sc)
        learned = [a for a in exp.algos if math.isfinite(overall[a]["D_dB"].mean)]
        best = max(learned, key=lambda a: overall[a]["D_dB"].mean) if learned else None
        traces = {}
        traces["static"] = episode_trace(self.ev._policy("static", None), cfg, exp.eval_seed)
        if best is not None:
            traces[f"{LABELS[best]} (seed {exp.seeds[0]})"] = episode_trace(
                self.ev._policy(RunSpec(best, preset, exp.seeds[0]), None), cfg, exp.eval_seed)
        traces["oracle"] = episode_trace(self.ev._policy("oracle", None), cfg, exp.eval_seed)
        fig_dir = self.out / "figures"
        f1, f2 = fig_dir / f"beam_{preset}.png", fig_dir / f"displacement_{preset}.png"
        fig_beam(traces, cfg, preset, f1)
        fig_displacement(traces["static"], cfg, preset, f2)
        return {"beam": f1, "displacement": f2, "best": best, "ref": sc}

    # ------------------------------------------------------------------ generalisation
    def generalisation(self) -> dict:
        exp = self.exp
        gen = {}
        if exp.cross_size:
            rows = {}
            for a in CROSS_SIZE_ALGOS:
                for tp in exp.presets:
                    for ep in exp.presets:
                        src = {s: RunSpec(a, tp, s) for s in exp.seeds}
                        rows[(a, tp, ep)] = {w: self.agg(src, [Scenario(ep, w, exp.ref_speed)]) for w in exp.winds}
                        rows[(a, tp, ep)]["all"] = self.agg(src, exp.ref_scenarios(ep))
            for ep in exp.presets:
                for p in ("phase_rule", "oracle"):
                    if p in exp.fixed_policies:
                        rows[(p, None, ep)] = {w: self.agg({None: p}, [Scenario(ep, w, exp.ref_speed)]) for w in exp.winds}
                        rows[(p, None, ep)]["all"] = self.agg({None: p}, exp.ref_scenarios(ep))
            gen["cross_size"] = rows
        if exp.cross_wind:
            rows = {}
            cw = exp.cross_wind
            for p in cw["presets"]:
                variants = [None] + list(cw["winds"])
                for tw in variants:
                    src = {s: RunSpec(CROSS_WIND_ALGO, p, s, tw) for s in cw["seeds"]}
                    rows[(p, tw)] = {w: self.agg(src, [Scenario(p, w, exp.ref_speed)]) for w in exp.winds}
                    rows[(p, tw)]["all"] = self.agg(src, exp.ref_scenarios(p))
            gen["cross_wind"] = rows
        if exp.noise and exp.noise_policies:
            rows = {}
            for p in exp.presets:
                for name in exp.noise_policies:
                    for sc in exp.noise_scenarios(p):
                        rows[(p, name, sc)] = self.agg(self.sources(name, p), [sc])
            gen["noise"] = rows
        return gen

    # ------------------------------------------------------------------ report
    def _stats_note(self) -> str:
        exp = self.exp
        return (f"± is the 95% confidence interval over the {len(exp.seeds)} training seeds "
                f"({', '.join(map(str, exp.seeds))}; Student t on the per-seed means, each the mean of {exp.episodes} "
                f"evaluation episodes per scenario). † marks values whose CI is over evaluation episodes instead "
                f"(pooled over the scenarios of the cell): the fixed policies, which do not depend on a training "
                f"seed, and learned ones when there is a single seed. M refined and M held-out are measured on the "
                + (f"first {exp.refined_episodes} episodes" if exp.refined_episodes != 1 else "first episode") + " of each cell at the last step only.")

    def write_report(self, res: dict, gen: dict, paper: dict) -> Path:
        exp, out = self.exp, self.out
        rel = lambda p: os.path.relpath(p, out)
        cmd = " ".join(["marl-vaa compare"] + getattr(self, "argv", []))
        L = [f"# Comparison: {exp.name}", "",
             f"Produced by `{cmd}` on {date.today().isoformat()} ({os.cpu_count()} CPU cores, {platform.machine()}, "
             f"Python {platform.python_version()}, torch {torch.__version__}, {exp.torch_threads} torch thread(s), CPU). "
             f"Wall time of this invocation {self.wall_seconds:.0f} s (training {self.train_seconds:.0f} s, "
             f"{self.ev.evaluated} cells evaluated in {self.ev.eval_seconds:.0f} s, {self.ev.reused} cells reused from "
             f"the cache). {self._stored_compute()} The experiment config is in `experiment.yaml` beside this file.", "",
             "Setup: learned policies " + (", ".join(LABELS[a] for a in exp.algos) or "none") +
             f", trained once per swarm size and seed (seeds {', '.join(map(str, exp.seeds))}) on the training env "
             f"`{json.dumps(_plain_yaml(exp.train_env))}`; fixed policies "
             + (", ".join(exp.fixed_policies) or "none") +
             f". Evaluation: every policy on the same {exp.episodes} held-out episodes (seed {exp.eval_seed}) per scenario; "
             f"scenarios = wind types {', '.join(exp.winds)} x mean speeds {', '.join(f'{v:g}' for v in exp.speeds)} m/s; "
             f"deterministic actions; wind parameters "
             + "; ".join(f"{w}: `{json.dumps(exp.wind_params_for(w))}`" for w in exp.winds if exp.wind_params_for(w))
             + ". D is the exact sphere directivity; M train sampler is the training env's sampler, M refined "
               f"`{exp.refined().describe()}`, M held-out a randomly rotated 4096-point Fibonacci set. "
               "Recovery fraction = (D - D_static) / (D_oracle - D_static) of a cell's mean dB values (n/a where the "
               f"oracle gains less than {MIN_GAP_DB:g} dB over static: nothing to recover).", "",
             self._stats_note(), ""]
        L += self._training_table()
        for p in exp.presets:
            L += self._preset_section(p, res[p])
        L += self._mappo_vs_ppo_la(res)
        L += self._generalisation_section(gen)
        L += self._paper_section(paper)
        L += ["## Figures", ""]
        for p in exp.presets:
            for k, title in (("training", "training curves"), ("d_vs_m", "D against M"), ("speed", "D and M against wind speed"),
                             ("beam", "beam before / degraded / recovered"), ("displacement", "swarm displacement")):
                f = res[p]["figs"].get(k)
                if f:
                    L.append(f"- {p}, {title}: [{rel(f)}]({rel(f)})")
        L.append("")
        path = out / "report.md"
        atomic_write_text(path, "\n".join(L) + "\n")
        return path

    def _training_table(self) -> list[str]:
        runs = self.exp.runs()
        if not runs:
            return []
        L = ["## Training runs", "", "| run | env steps | wall time (s) | env steps / s | finished | stopped by |",
             "|---|---|---|---|---|---|"]
        for spec in runs:
            meta = run_meta(self.out / "runs" / spec.label)
            steps, wall = meta.get("env_steps"), meta.get("wall_time_s")
            sps = f"{steps / wall:.0f}" if steps and wall else "-"
            budget = self.exp.train_config(spec, self.out).train
            total, cap = budget.get("total_env_steps"), budget.get("max_wall_time_s")
            if "stopped_by" in meta:
                stop = meta["stopped_by"]
            elif steps is not None and total is not None and steps >= total:
                stop = f"env-step budget ({total})"
            elif wall is not None and cap is not None and wall >= cap:
                stop = f"wall-time cap ({cap:g} s): not reproducible"
            else:
                stop = "-"
            L.append(f"| {spec.label} | {steps if steps is not None else '-'} | {f'{wall:.0f}' if wall else '-'} | {sps} | "
                     f"{meta.get('finished', '-')} | {stop} |")
        return L + [""]

    def _stored_compute(self) -> str:
        """Training and evaluation seconds summed over every run and cell in ``out`` (all invocations)."""
        train_s, n_runs = 0.0, 0
        for spec in self.exp.runs():
            wall = run_meta(self.out / "runs" / spec.label).get("wall_time_s")
            if wall:
                train_s, n_runs = train_s + float(wall), n_runs + 1
        eval_s, n_cells = 0.0, 0
        for c in (self.out / "cells").rglob("*.json"):
            if c.parent.name in ("_reference", "paper_values"):
                continue
            try:
                eval_s += float(json.loads(c.read_text()).get("eval_seconds", 0.0))
                n_cells += 1
            except (OSError, json.JSONDecodeError, TypeError, ValueError):
                pass
        return (f"Compute stored in this folder over all invocations: {n_runs} training runs, {train_s:.0f} s; "
                f"{n_cells} evaluated cells, {eval_s:.0f} s (oracle references and paper values not counted).")

    def _preset_section(self, preset: str, r: dict) -> list[str]:
        exp = self.exp
        pols = self.policies()
        rel = lambda p: os.path.relpath(p, self.out)
        n = r["figs"]["ref"]
        L = [f"## {preset}", ""]
        for mk in ("D_dB", "M_dB", "M_refined_dB"):
            L += [f"### {METRIC_LABELS[mk]} by policy and wind type (mean over speeds {', '.join(f'{v:g}' for v in exp.speeds)} m/s)", "",
                  "| policy | " + " | ".join(exp.winds) + " | all |", "|---" * (len(exp.winds) + 2) + "|"]
            for p in pols:
                L.append(f"| {LABELS.get(p, p)} | " + " | ".join(fmt(r["by_wind"][(p, w)][mk]) for w in exp.winds)
                         + f" | {fmt(r['overall'][p][mk])} |")
            L.append("")
        L += [f"### Overall ({len(exp.winds)} wind types x {len(exp.speeds)} speeds)", "",
              "| policy | seeds | " + " | ".join(METRIC_LABELS[k] for k in METRICS) + " |", "|---" * (len(METRICS) + 2) + "|"]
        for p in pols:
            o = r["overall"][p]
            ns = o["D_dB"].n_seeds
            L.append(f"| {LABELS.get(p, p)} | {ns if p in exp.algos else '- (fixed)'} | "
                     + " | ".join(fmt(o[k], 3 if k in ("latency_ms_per_decision", "recovery_fraction") else 2) for k in METRICS) + " |")
        L += ["", f"Episodes per cell: {exp.episodes} ({exp.refined_episodes} with refined / held-out M).", ""]
        figs = r["figs"]
        if "training" in figs:
            L += [f"![training curves {preset}]({rel(figs['training'])})", ""]
        L += [f"![D against M {preset}]({rel(figs['d_vs_m'])})", "", f"![D and M against speed {preset}]({rel(figs['speed'])})", "",
              f"Beam around the BS in one evaluation episode ({n.wind} at {n.speed:g} m/s, seed {exp.eval_seed}, env 0), before "
              "the wind, degraded with the static weights at the last step, and after recovery by the learned policy with "
              f"the highest overall D ({LABELS.get(figs['best'], 'none') if figs['best'] else 'none'}) and by the oracle:", "",
              f"![beam {preset}]({rel(figs['beam'])})", "", f"![displacement {preset}]({rel(figs['displacement'])})", ""]
        return L

    def _mappo_vs_ppo_la(self, res: dict) -> list[str]:
        exp = self.exp
        cols = [p for p in ("mappo", "ppo_la", "phase_rule", "oracle", "static") if p in self.policies()]
        if not ({"mappo", "ppo_la"} & set(cols)):
            return []
        L = ["## Decentralised MAPPO vs centralised PPO-LA vs the oracle", "",
             "MAPPO: each UAV's weight from its own local observation (shared actor); PPO-LA: one centralised LSTM actor "
             "on the global state; oracle: per-step amplitude optimum with full knowledge (the ceiling of amplitude-only "
             "control); phase_rule: the local rule w_i = max(0, cos delta_i); static: no recovery. D in dB and recovery "
             "fraction, mean over speeds.", "",
             "| N | wind | " + " | ".join(f"D {LABELS[c]}" for c in cols) + " | "
             + " | ".join(f"recovery {LABELS[c]}" for c in cols if c in ("mappo", "ppo_la")) + " |",
             "|---" * (2 + len(cols) + len([c for c in cols if c in ("mappo", "ppo_la")])) + "|"]
        for p in exp.presets:
            n = self._n(p)
            for w in exp.winds + ["all"]:
                get = (lambda c: res[p]["overall"][c]) if w == "all" else (lambda c: res[p]["by_wind"][(c, w)])
                L.append(f"| {n} | {w} | " + " | ".join(fmt(get(c)["D_dB"]) for c in cols) + " | "
                         + " | ".join(fmt(get(c)["recovery_fraction"], 3) for c in cols if c in ("mappo", "ppo_la")) + " |")
        return L + [""]

    def _n(self, preset: str) -> int:
        from .config import load_env_config

        return load_env_config(preset).n_uavs

    def _generalisation_section(self, gen: dict) -> list[str]:
        exp = self.exp
        if not gen:
            return []
        L = ["## Generalisation", "",
             f"Reference scenario: every evaluated wind type at {exp.ref_speed:g} m/s (cross-size, cross-wind); "
             f"{exp.ref_wind} at {exp.ref_speed:g} m/s (noise). D in dB.", ""]
        if "cross_size" in gen:
            L += ["### Cross-size: MAPPO trained on one swarm size, run on another", "",
                  "MAPPO's actor maps one UAV's local observation (no agent id: the same length for any N) to its weight, "
                  "so the same parameters can fly any swarm size. Native rows (trained = evaluated) are the main grid's cells.", "",
                  "| policy | trained on | evaluated on | " + " | ".join(exp.winds) + " | all |", "|---" * (len(exp.winds) + 4) + "|"]
            for (a, tp, ep), row in gen["cross_size"].items():
                L.append(f"| {LABELS.get(a, a)} | {tp or '-'} | {ep} | " + " | ".join(fmt(row[w]["D_dB"]) for w in exp.winds)
                         + f" | {fmt(row['all']['D_dB'])} |")
            L.append("")
        if "cross_wind" in gen:
            cw = exp.cross_wind
            L += ["### Cross-wind: MAPPO trained on a single wind type, run on every wind type", "",
                  f"Same budget and hyperparameters as the main MAPPO runs; seeds {', '.join(map(str, cw['seeds']))}. "
                  "'train_env wind' is the main run (trained on the experiment's training wind).", "",
                  "| N | trained on | " + " | ".join(exp.winds) + " | all |", "|---" * (len(exp.winds) + 3) + "|"]
            for (p, tw), row in gen["cross_wind"].items():
                L.append(f"| {self._n(p)} | {tw or 'train_env wind (' + str(exp.train_env.get('wind', 'preset')) + ')'} | "
                         + " | ".join(fmt(row[w]["D_dB"]) for w in exp.winds) + f" | {fmt(row['all']['D_dB'])} |")
            L.append("")
        if "noise" in gen:
            L += [f"### Noise robustness ({exp.ref_wind} at {exp.ref_speed:g} m/s)", "",
                  "position_noise: std (m) of each UAV's own position estimate (at 0.1 m wavelength 1 cm is 0.63 rad of "
                  "phase); wind_speed_noise: std (m/s) of the shared wind-speed estimate. The policies were trained without "
                  "noise. D (dB) / reward.", ""]
            for p in exp.presets:
                scs = exp.noise_scenarios(p)
                cfgs = [exp.eval_env_config(s) for s in scs]
                hdr = [f"pos {c.position_noise:g} m, wind {c.wind_speed_noise:g} m/s" for c in cfgs]
                L += [f"{p}:", "", "| policy | " + " | ".join(hdr) + " |", "|---" * (len(hdr) + 1) + "|"]
                for name in exp.noise_policies:
                    L.append(f"| {LABELS.get(name, name)} | " + " | ".join(
                        f"{fmt(gen['noise'][(p, name, s)]['D_dB'])} / {fmt(gen['noise'][(p, name, s)]['reward'])}" for s in scs) + " |")
                L.append("")
        return L

    def _paper_section(self, paper: dict) -> list[str]:
        exp = self.exp
        L = ["## The paper's values beside ours", ""]
        if not any(paper.values()):
            return L + ["Not measured (paper_values.swarms is 0).", ""]
        L += [f"Measured on {exp.paper_swarms} random paper-geometry swarms (seed {exp.paper_seed}) in their initial "
              "calibrated state (t = 0: phases steered to the BS, the amplitude optimum as weights; the state the paper "
              "reports its initial values for). 'Paper's way': directivity normalised by the upper hemisphere "
              "(`directivity(..., domain=\"upper_hemisphere\")`) and M on a 1-degree theta-phi grid (`GridSampler(1.0)`); "
              f"'exact': the closed-form sphere directivity and M with `{exp.refined().describe()}`. Mean ± 95% CI over swarms.", "",
              "| N | quantity | paper | ours, paper's way | ours, exact | ours, the preset's training sampler |",
              "|---|---|---|---|---|---|"]
        for p in exp.presets:
            d = paper.get(p)
            if not d:
                continue
            n, v = d["n_uavs"], d["values"]
            mc = lambda k: fmt(Agg(*mean_ci(v[k]), len(v[k]), "swarms"))
            rep = PAPER_REPORTED.get(n, {})
            L.append(f"| {n} | D (dB) | {rep.get('D_dB', 'n/a')} | {mc('D_hemisphere_dB')} | {mc('D_sphere_dB')} | - |")
            L.append(f"| {n} | M (dB) | {rep.get('M_dB', 'n/a')} | {mc('M_grid1_dB')} | {mc('M_refined_dB')} | "
                     f"{mc('M_train_sampler_dB')} ({d.get('train_sampler', '')}) |")
        L += ["", "Why the numbers differ (PHYSICS.md, docs/physics.md):", "",
              "- D, 16 UAVs: the paper's 15 dB is what normalising by the upper hemisphere only gives: the denominator "
              "halves for spacings >> lambda, so D reads 10 log10 2 = +3.01 dB high (12.04 + 3.01 = 15.05 dB), whatever "
              "the beam direction (the BS is below the swarm, so it is not even the half-space the beam points into). The "
              "exact sphere directivity of N isotropic elements spaced >> lambda is at most N: 12.04 dB.",
              "- D, 8 UAVs: 8.25 dB fits neither convention (full coherence gives 9.03 dB on the sphere, 12.04 dB on the "
              "hemisphere). Under the sphere convention it is 0.78 dB below full coherence (physically possible); under the "
              "hemisphere one it would mean a 3.8 dB loss at the calibrated optimum. The paper does not say enough to tell; "
              "we do not try to reproduce it.",
              "- M: the maximum sidelobe level depends on how finely the sphere is searched. The main lobe of a 50 m "
              "aperture at 0.1 m is 2-5 mrad wide and a random sparse array has ~(L/lambda)^2 ~ 10^6 sidelobes, whose peak "
              "approaches full coherence: the true M is near 0 dB for 8 UAVs and about -0.7 to -1 dB for 16. A 1-degree "
              "grid (17 mrad) and a few thousand directions miss the highest lobes and read lower; the paper's -1.07 / "
              "-3.5 dB are of the size a ~4096-direction search gives (last column), i.e. sampling artefacts, not the "
              "physical sidelobe level. That is why every M in this report names its sampler, and why the refined value "
              "is reported beside the training-sampler value.", ""]
        return L


# ====================================================================== CLI
def plan(exp: Experiment) -> str:
    runs = exp.runs()
    n_cells = 0
    for p in exp.presets:
        n_pol = len(exp.algos) * len(exp.seeds) + len(exp.fixed_policies)
        n_cells += n_pol * len(exp.grid(p))
    lines = [f"experiment {exp.name}: {len(runs)} training runs, ~{n_cells} main evaluation cells "
             f"({exp.episodes} episodes, {exp.refined_episodes} refined) + generalisation cells"]
    for spec in runs:
        b = exp.train_config(spec, Path("out") / exp.name).train
        lines.append(f"  {spec.label}: max_wall_time_s={b.get('max_wall_time_s')}, total_env_steps={b.get('total_env_steps')}")
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="experiment YAML (configs/experiments/<name>.yaml)")
    p.add_argument("--out", default=None, help="output folder (default out/<experiment name>)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override, dotted keys, YAML values: --set eval.episodes=5 --set seeds=[0]")
    p.add_argument("--plan", action="store_true", help="print the runs and cell counts, do nothing")
    p.add_argument("--presets", default=None, metavar="P1,P2",
                   help="partial run for one worker: train and evaluate these presets only, no report; workers "
                        "on disjoint presets may run at once on the same --out, then one run without it "
                        "writes the report")
    a = p.parse_args(argv)
    try:
        exp = load_experiment(a.config, a.set)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"marl-vaa compare: {e}")
    if a.plan:
        print(plan(exp))
        return
    out = Path(a.out) if a.out else Path("out") / exp.name
    cmp_ = Comparison(exp, out, log=lambda s: print(s, flush=True))
    cmp_.argv = list(argv if argv is not None else sys.argv[2:])
    try:
        cmp_.run(only_presets=[x.strip() for x in a.presets.split(",") if x.strip()] if a.presets else None)
    except ValueError as e:
        raise SystemExit(f"marl-vaa compare: {e}")


if __name__ == "__main__":
    main()
