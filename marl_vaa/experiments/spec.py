"""The experiment spec: the YAML schema of ``marl-vaa compare``, its validation, and the training
runs and evaluation scenarios it asks for.

An experiment YAML (every key is checked; unknown keys and bad values raise ValueError naming the
key and the allowed values)::

    name: paper                                   # output folder out/<name>; letters, digits, - _ .
    algos: [mappo, ppo_la, ppo, ddpg, sac, dqn]   # learned; each trained once per preset and seed
    fixed_policies: [static, phase_rule, oracle]  # non-learning, evaluated everywhere (once: no seed)
    presets: [paper-8, paper-16]
    seeds: [0, 1, 2]                              # training seeds
    torch_threads: 1                              # torch.set_num_threads for training and evaluation (default 1)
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
      refined_sampler: {top_k: 1024, rounds: 40}       # RefinedSampler arguments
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
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional


from ..config import FIELD_NAMES, EnvConfig, load_env_config, preset_names
from ..evaluate import EVAL_SEED
from ..physics import RefinedSampler
from ..train import ALGOS, TrainConfig, apply_sets, load_train_config, read_config_dir
from ..wind import WIND_MODELS
from ..yaml_input import read_yaml_mapping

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

def n_uavs_of(preset: str) -> int:
    """The swarm size N of a preset."""
    return load_env_config(preset).n_uavs


def _default_base_configs() -> Path:
    """The package's training configs (``train.read_config_dir``), else ``configs`` in the cwd (checked when used)."""
    try:
        return read_config_dir()
    except FileNotFoundError:
        return Path("configs")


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
        """The raw ``<base_configs>/<algo>-<preset>.yaml`` mapping (ValueError when missing or for another algo)."""
        path = self.base_configs / f"{algo}-{preset}.yaml"
        if not path.is_file():
            raise ValueError(f"no base training config {path} for algo {algo!r} on preset {preset!r} "
                             f"(base_configs: {self.base_configs})")
        data = read_yaml_mapping(path, what="training config")
        if data.get("algo") != algo:
            raise ValueError(f"{path}: algo is {data.get('algo')!r}, expected {algo!r}")
        return data

    def train_config(self, spec: RunSpec, out: Path) -> TrainConfig:
        """The validated training config of run ``spec`` with its run directory under ``out/runs``."""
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
        """Every training run: each algorithm x preset x seed, then the cross-wind variants."""
        out = [RunSpec(a, p, s) for p in self.presets for a in self.algos for s in self.seeds]
        cw = self.cross_wind
        if cw:
            out += [RunSpec(CROSS_WIND_ALGO, p, s, w) for p in cw["presets"] for w in cw["winds"] for s in cw["seeds"]]
        return out

    # ------------------------------------------------------------------ evaluation
    def wind_params_for(self, wind: str) -> dict:
        """Evaluation wind parameters of a wind type: the defaults updated by ``eval.wind_params``."""
        return copy.deepcopy({**DEFAULT_WIND_PARAMS.get(wind, {}), **self.wind_params.get(wind, {})})

    def eval_env_config(self, sc: Scenario) -> EnvConfig:
        """The EnvConfig of an evaluation scenario (see the module docstring for how it is built)."""
        env = {k: v for k, v in copy.deepcopy(self.train_env).items() if k not in WIND_KEYS}
        env.update(copy.deepcopy(self.eval_env))
        env.update(wind=sc.wind, wind_speed=float(sc.speed), wind_params=self.wind_params_for(sc.wind))
        for k in NOISE_KEYS:
            if getattr(sc, k) is not None:
                env[k] = float(getattr(sc, k))
        return load_env_config(sc.preset, **env)

    def base_noise(self, key: str) -> float:
        """The train_env / eval.env value of a noise key (m for position_noise, m/s for wind_speed_noise)."""
        return float({**self.train_env, **self.eval_env}.get(key, 0.0))

    def grid(self, preset: str) -> list[Scenario]:
        """The main evaluation grid of ``preset``: every wind type x mean speed (m/s)."""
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

    def refined(self) -> RefinedSampler:
        """The refined sampler of M refined (``eval.refined_sampler``)."""
        return RefinedSampler(**self.refined_sampler)


def load_experiment(path: Optional[str | Path] = None, sets: Optional[list[str]] = None,
                    data: Optional[dict] = None) -> Experiment:
    """Read an experiment YAML (or ``data``), apply ``--set key=value`` overrides (dotted keys), validate."""
    if data is None:
        if path is None:
            raise ValueError("an experiment config is required (--config configs/experiments/<name>.yaml)")
        try:
            data = read_yaml_mapping(path, what="experiment config")
        except FileNotFoundError as e:
            raise ValueError(str(e)) from None
    if not isinstance(data, dict):
        raise ValueError(f"an experiment config must be a mapping of {', '.join(TOP_KEYS)}")
    return _validate(apply_sets(data, sets))


def _validate(data: dict) -> Experiment:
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
    threads = _int("torch_threads", data.get("torch_threads", 1), 1)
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

