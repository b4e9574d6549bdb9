"""The experiment spec: the YAML schema of ``marl-vaa compare``, its validation, and the training
runs and evaluation scenarios it asks for.

An experiment YAML (every key is checked; unknown keys and bad values raise ValueError naming the
key and the allowed values)::

    name: paper                                   # output folder out/<name>; letters, digits, - _ .
    algos: [mappo, ppo_la, ppo, ddpg, sac, dqn]   # learned; each trained once per preset and seed
    fixed_policies: [static, phase_rule, oracle]  # non-learning, evaluated everywhere (once: no seed)
    fixed_presets: {clairvoyant: [realistic-8]}   # optional: a fixed policy only on these presets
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
      motions: [hold, drift]                      # motion models evaluated (default: the train_env / preset one);
                                                  #   every scenario cell exists once per motion
      motion_params: {drift: {}}                  # per motion, for a motion other than the base one (default {})
    variants:                                     # optional: learned policies beyond algos, each an algorithm +
      mappo_phasor: {algo: mappo, env: {shared: phasor}}   #   a base config + env / train overrides
      ppo_la_shared:
        config: ppo_la_shared                     # <base_configs>/ppo_la_shared-<preset>.yaml (default: <algo>);
                                                  #   or {preset: file stem} per preset
        train: {total_env_steps: 200000}          # merged into the base config's train block
        preset_train: {paper-8: {total_env_steps: 96000}}   # then this, per preset (default {})
        seeds: {realistic-8: [0, 1, 2, 3, 4]}     # a list, or per preset (default: seeds); a preset left out
        presets: [realistic-8]                    #   of a mapping, or of presets (default: all), has no run
    generalisation:                               # optional
      wind: dryden                                # reference scenario (default: dryden if evaluated, else
      speed: 6.0                                  #   the first wind; the middle speed)
      motion: hold                                # reference motion (default: the first of eval.motions)
      cross_size: true                            # MAPPO trained on one preset run on the others; or groups
                                                  #   [[paper-8, paper-16], [realistic-8, realistic-16]]
      cross_size_policies: [mappo, mappo_phasor]  # default: every learned policy of algo mappo
      cross_wind: [dryden, shear]                 # MAPPO trained on one wind type only, run on every wind;
                                                  #   or {winds: [...], presets: [...], seeds: [...], policy: mappo}
      noise: {position_noise: [0.0, 0.01, 0.02], wind_speed_noise: [0.0, 1.0],
              position_bias_sigma: [0.0, 0.02], obs_delay_steps: [0, 1, 2]}   # keys: position_noise,
                                                  #   wind_speed_noise, position_bias_sigma, velocity_noise,
                                                  #   wind_speed_bias_sigma (m, m/s), obs_delay_steps (steps)
      noise_policies: [mappo, ppo_la, phase_rule]   # default: those of them in the experiment
      consensus:                                  # the decentralisation trade-off (optional)
        rounds: [0, 1, 2, 5, exact]               # consensus_rounds; exact: the exact mean (consensus_rounds null)
        comm_range: [20.0, 40.0]                  # communication ranges (m)
        policies: [mappo_phasor, consensus_rule]  # policies that read the shared phasor (shared: phasor)
        references: [ppo_la, oracle]              # horizontal lines (default: the learned policies of a
                                                  #   centralised algorithm, then oracle / clairvoyant)
    paper_values: {swarms: 20, seed: 2025}        # initial calibrated swarms for the paper comparison; swarms: 0
                                                  #   skips it (null or absent: these defaults, as every section)

Training configs: ``<base_configs>/<algo>-<preset>.yaml`` gives the hyperparameters; its env is
replaced by ``{preset} + train_env`` (only the algorithm-bound env keys action_mode, n_levels and
info_oracle are kept from the base), ``seed`` and ``run_dir`` are set and ``train_budget[algo]`` is
merged into its train block. Evaluation env: the preset + ``train_env`` without its wind keys
(wind, wind_speed, wind_params) + ``eval.env`` + the scenario's wind, speed and wind parameters.
Default wind parameters: dryden ``{intensity: moderate}``; schedule ``{segments: [[0.0, constant],
[33.0, shear], [66.0, dryden, {intensity: moderate}]]}`` (times in s, a 100 s episode).

A variant is trained like an algorithm (per preset and seed, run folder ``runs/<variant>-<preset>-s<seed>``)
from its own base config, with ``variants.<name>.env`` added to its training env and (without its wind
and motion keys: those shape training only, such as ``motion: mixed``; evaluation flies the scenario's)
to its evaluation env, so the policy sees what it was trained on (such as ``shared: phasor``), and
``variants.<name>.train`` then ``preset_train[preset]`` merged into the train block (``train_budget`` is
for ``algos``). A consensus-sweep policy must be evaluated with ``shared: phasor`` (checked). Policies that read the swarm's shared
mean phasor (``PHASOR_POLICIES``: consensus_rule, kalman_consensus_rule) are evaluated with
``shared: phasor`` set in their evaluation env, so the phasor they read is the one the swarm shares
(sharing is observation only: the wind, the motion and the oracle reference are the same).

Evaluation motions: a scenario whose motion is the base one (the train_env / preset motion) keeps the
cell file name of an experiment without ``eval.motions``, so adding ``drift`` reuses every hold cell.
Generalisation scenarios (cross-size, cross-wind, noise, consensus) are the reference wind and speed
under the reference motion. ``generalisation.noise`` sweeps one key at a time from the scenario's own
value (the preset + train_env + eval.env one; a value equal to it is the plain reference scenario).
The consensus sweep evaluates each policy with ``consensus_rounds`` and ``comm_range`` set (every
rounds value at every range; ``exact`` is one scenario, the range does not matter for the exact mean).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional


from ..algos.policies import POLICY_NAMES
from ..config import FIELD_NAMES, SB3_MAX_SEED, EnvConfig, check_seed, load_env_config, preset_names
from ..evaluate import EVAL_SEED
from ..motion import MOTION_MODELS
from ..physics import RefinedSampler
from ..train import ALGOS, TrainConfig, apply_sets, literal_run_dir, load_train_config, read_config_dir
from ..wind import WIND_MODELS
from ..resources import find_config
from ..yaml_input import read_yaml_mapping

TOP_KEYS = ("name", "algos", "variants", "fixed_policies", "fixed_presets", "presets", "seeds", "torch_threads",
            "base_configs", "train_env", "train_budget", "eval", "generalisation", "paper_values")
REQUIRED_KEYS = ("name", "presets", "seeds", "eval")
EVAL_KEYS = ("episodes", "winds", "speeds", "refined_episodes", "seed", "wind_params", "refined_sampler", "env",
             "motions", "motion_params")
GEN_KEYS = ("wind", "speed", "motion", "cross_size", "cross_size_policies", "cross_wind", "noise", "noise_policies",
            "consensus")
CROSS_WIND_KEYS = ("winds", "presets", "seeds", "policy")
VARIANT_KEYS = ("algo", "config", "env", "train", "preset_train", "seeds", "presets")
CONSENSUS_KEYS = ("rounds", "comm_range", "policies", "references", "presets")
NOISE_KEYS = ("position_noise", "wind_speed_noise")  # Scenario fields (the first release's noise sweep)
#: generalisation.noise keys: EnvConfig fields swept one at a time (m, m/s or steps) and their cell-label codes
NOISE_SWEEP_KEYS = {"position_noise": "pn", "wind_speed_noise": "wn", "position_bias_sigma": "pb",
                    "velocity_noise": "vn", "wind_speed_bias_sigma": "wb", "obs_delay_steps": "delay"}
INTEGER_SWEEP_KEYS = ("obs_delay_steps",)
CONSENSUS_CODES = {"consensus_rounds": "cr", "comm_range": "range"}
OVERRIDE_CODES = {**{k: v for k, v in NOISE_SWEEP_KEYS.items() if k not in NOISE_KEYS}, **CONSENSUS_CODES}
EXACT = "exact"  # consensus rounds: the exact mean (EnvConfig consensus_rounds null)
#: fixed policies that read the swarm's shared mean phasor: evaluated with shared: phasor (see above)
PHASOR_POLICIES = ("consensus_rule", "kalman_consensus_rule")
#: EnvConfig fields that change only what the UAVs observe, never the physics or a random draw: the oracle
#: reference of a cell is solved with them at their defaults (shared by every sharing mode and round count)
SHARING_FIELDS = ("shared", "consensus_rounds", "comm_range")
CENTRALISED_ALGOS = ("ppo_la", "ppo", "ddpg", "sac", "dqn")  # one actor on the global state
PAPER_KEYS = ("swarms", "seed")
WIND_KEYS = ("wind", "wind_speed", "wind_params")
#: keys of a variant's env that shape its training only: evaluation flies the scenario's wind and motion
VARIANT_TRAIN_ONLY_KEYS = WIND_KEYS + ("motion", "motion_params")
#: motion models for training only (``mixed``: half the envs drift); an evaluation scenario flies one of the others
TRAINING_MOTIONS = ("mixed",)
EVAL_MOTIONS = tuple(sorted(m for m in MOTION_MODELS if m not in TRAINING_MOTIONS))
ALGO_ENV_KEYS = ("action_mode", "n_levels", "info_oracle")  # kept from the base config's env
FIXED_POLICIES = tuple(POLICY_NAMES)  # every non-learning policy of the registry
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


def _int(where: str, value, lo: int, hi: Optional[int] = None) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < lo or (hi is not None and value > hi):
        allowed = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{where} must be an integer {allowed}, got {value!r}")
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
    """One training run: algorithm, preset, seed, an optional single-wind variant (cross-wind) and the
    name of the experiment's policy variant it belongs to (None: the plain algorithm)."""

    algo: str
    preset: str
    seed: int
    wind: Optional[str] = None  # None: the experiment's train_env wind; else trained on this wind type only
    variant: Optional[str] = None  # a key of the experiment's variants

    @property
    def name(self) -> str:
        """The policy's name in the experiment: the variant, else the algorithm."""
        return self.variant or self.algo

    @property
    def label(self) -> str:
        return f"{self.name}-{self.preset}" + (f"-wind_{self.wind}" if self.wind else "") + f"-s{self.seed}"


def _fmt(v) -> str:
    return EXACT if v is None else f"{v:g}"


@dataclass(frozen=True)
class Scenario:
    """One evaluation scenario: preset, wind type, mean wind speed (m/s), and what differs from the
    experiment's evaluation env (None / empty: nothing)."""

    preset: str
    wind: str
    speed: float
    position_noise: Optional[float] = None  # None: the train_env / eval.env value (default 0)
    wind_speed_noise: Optional[float] = None
    motion: Optional[str] = None  # None: the base motion (train_env / preset)
    overrides: tuple = ()  # ((EnvConfig field, value), ...) of OVERRIDE_CODES, sorted by field

    @property
    def label(self) -> str:
        s = f"{self.preset}_{self.wind}_v{self.speed:g}"
        if self.position_noise is not None:
            s += f"_pn{self.position_noise:g}"
        if self.wind_speed_noise is not None:
            s += f"_wn{self.wind_speed_noise:g}"
        if self.motion is not None:
            s += f"_{self.motion}"
        for k, v in self.overrides:
            s += f"_{OVERRIDE_CODES[k]}{_fmt(v)}"
        return s


@dataclass
class Variant:
    """A learned policy variant: algorithm, base config file stem per preset, env and train overrides,
    training seeds per preset (a preset without seeds has no run of the variant)."""

    name: str
    algo: str
    config: dict  # {preset: file stem under base_configs}
    env: dict
    train: dict
    seeds: dict  # {preset: [seed, ...]}
    preset_train: dict = field(default_factory=dict)  # {preset: train overrides merged over train}

    def train_for(self, preset: str) -> dict:
        """The train overrides of this variant on ``preset``: ``train`` updated by ``preset_train[preset]``."""
        return {**self.train, **self.preset_train.get(preset, {})}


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
    cross_wind: dict  # {} or {"winds": [...], "presets": [...], "seeds": [...], "policy": name}
    noise: dict
    noise_policies: list
    paper_swarms: int
    paper_seed: int
    raw: dict = field(default_factory=dict)
    fixed_presets: dict = field(default_factory=dict)  # {fixed policy: [preset, ...]}; absent: every preset
    variants: dict = field(default_factory=dict)  # {name: Variant}
    motions: list = field(default_factory=list)  # [] : the base motion only
    motion_params: dict = field(default_factory=dict)
    ref_motion: Optional[str] = None  # None: the base motion
    cross_size_groups: list = field(default_factory=list)  # [[preset, ...], ...]
    cross_size_policies: list = field(default_factory=list)
    consensus: dict = field(default_factory=dict)  # {} or {"rounds", "comm_range", "policies", "references", "presets"}
    _presets: dict = field(default_factory=dict, repr=False, compare=False)  # preset name -> its EnvConfig (read once)
    _configs: dict = field(default_factory=dict, repr=False, compare=False)  # (Scenario, policy) -> EnvConfig; path -> YAML

    # ------------------------------------------------------------------ policies
    def learned(self) -> list[str]:
        """Every learned policy: the algorithms, then the variants."""
        return list(self.algos) + list(self.variants)

    def algo_of(self, name: str) -> Optional[str]:
        """The training algorithm of a learned policy (None for a fixed policy)."""
        if name in self.variants:
            return self.variants[name].algo
        return name if name in self.algos else None

    def seeds_of(self, name: str, preset: str) -> list:
        """The training seeds of a learned policy on ``preset`` ([] where it has no run)."""
        if name in self.variants:
            return list(self.variants[name].seeds.get(preset, []))
        return list(self.seeds) if name in self.algos else []

    def on_preset(self, name: str, preset: str) -> bool:
        """Whether policy ``name`` is compared on ``preset`` (a fixed policy everywhere, a learned one where it has seeds)."""
        if name in self.learned():
            return bool(self.seeds_of(name, preset))
        return preset in self.fixed_presets.get(name, [preset])

    def run_spec(self, name: str, preset: str, seed: int, wind: Optional[str] = None) -> RunSpec:
        """The RunSpec of learned policy ``name`` on ``preset`` with ``seed``."""
        if name in self.variants:
            return RunSpec(self.variants[name].algo, preset, seed, wind, variant=name)
        return RunSpec(name, preset, seed, wind)

    def policy_env(self, name: Optional[str]) -> dict:
        """The EnvConfig overrides a policy is evaluated with: a variant's env (without its wind and motion
        keys), ``shared: phasor`` for the PHASOR_POLICIES, {} otherwise."""
        if name in self.variants:
            return {k: copy.deepcopy(v) for k, v in self.variants[name].env.items() if k not in VARIANT_TRAIN_ONLY_KEYS}
        if name in PHASOR_POLICIES:
            return {"shared": "phasor"}
        return {}

    # ------------------------------------------------------------------ training
    def base_config(self, algo: str, preset: str, stem: Optional[str] = None) -> dict:
        """The raw ``<base_configs>/<stem>.yaml`` mapping (default stem ``<algo>-<preset>``); ValueError
        when missing or for another algo."""
        path = self.base_configs / f"{stem or f'{algo}-{preset}'}.yaml"
        if not path.is_file():
            raise ValueError(f"no base training config {path} for algo {algo!r} on preset {preset!r} "
                             f"(base_configs: {self.base_configs})")
        if path not in self._configs:
            self._configs[path] = read_yaml_mapping(path, what="training config")
        data = copy.deepcopy(self._configs[path])
        if data.get("algo") != algo:
            raise ValueError(f"{path}: algo is {data.get('algo')!r}, expected {algo!r}")
        return data

    def train_config(self, spec: RunSpec, out: Path) -> TrainConfig:
        """The validated training config of run ``spec`` with its run directory under ``out/runs``."""
        var = self.variants.get(spec.variant) if spec.variant else None
        base = self.base_config(spec.algo, spec.preset, var.config.get(spec.preset) if var else None)
        base_env = base.get("env") or {}
        env = {"preset": spec.preset, **{k: base_env[k] for k in ALGO_ENV_KEYS if k in base_env},
               **copy.deepcopy(self.train_env), **copy.deepcopy(var.env if var else {})}
        if spec.wind is not None:
            env = self._single_wind_env(env, spec.wind)
        extra = var.train_for(spec.preset) if var else self.train_budget.get(spec.algo, {})
        train_hp = {**(base.get("train") or {}), **copy.deepcopy(extra)}
        data = {"algo": spec.algo, "seed": int(spec.seed), "run_dir": literal_run_dir(out / "runs" / spec.label), "env": env,
                "train": train_hp, "checkpoint_every": base.get("checkpoint_every", 10),
                "torch_threads": self.torch_threads}
        try:
            return load_train_config(data=data)
        except ValueError as e:
            where = (f"variants.{spec.variant}" if var else f"train_env / train_budget.{spec.algo} on "
                     f"{spec.algo}-{spec.preset}.yaml")
            raise ValueError(f"training config for {spec.label} ({where}): {e}") from None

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
        """Every training run: per preset each algorithm x seed then each variant x its seeds, then the
        cross-wind runs."""
        out = []
        for p in self.presets:
            out += [RunSpec(a, p, s) for a in self.algos for s in self.seeds]
            out += [self.run_spec(v, p, s) for v in self.variants for s in self.seeds_of(v, p)]
        cw = self.cross_wind
        if cw:
            out += [self.run_spec(cw["policy"], p, s, w) for p in cw["presets"] for w in cw["winds"] for s in cw["seeds"]]
        return out

    # ------------------------------------------------------------------ evaluation
    def wind_params_for(self, wind: str) -> dict:
        """Evaluation wind parameters of a wind type: the defaults updated by ``eval.wind_params``."""
        return copy.deepcopy({**DEFAULT_WIND_PARAMS.get(wind, {}), **self.wind_params.get(wind, {})})

    def eval_env_config(self, sc: Scenario, policy: Optional[str] = None) -> EnvConfig:
        """The EnvConfig of an evaluation scenario for ``policy`` (None: the plain scenario; see the
        module docstring for how it is built). Built once per (scenario, policy); treat it as read-only."""
        key = (sc, policy if policy in self.variants or policy in PHASOR_POLICIES else None)
        if key not in self._configs:
            self._configs[key] = self._build_eval_env(sc, policy)
        return self._configs[key]

    def _build_eval_env(self, sc: Scenario, policy: Optional[str]) -> EnvConfig:
        env = {k: v for k, v in copy.deepcopy(self.train_env).items() if k not in WIND_KEYS}
        env.update(copy.deepcopy(self.eval_env))
        env.update(self.policy_env(policy))
        env.update(wind=sc.wind, wind_speed=float(sc.speed), wind_params=self.wind_params_for(sc.wind))
        for k in NOISE_KEYS:
            if getattr(sc, k) is not None:
                env[k] = float(getattr(sc, k))
        if sc.motion is not None:
            env.update(motion=sc.motion, motion_params=copy.deepcopy(self.motion_params.get(sc.motion, {})))
        env.update(dict(sc.overrides))
        if sc.preset not in self._presets:
            self._presets[sc.preset] = load_env_config(sc.preset)
        return self._presets[sc.preset].replace("the experiment's scenario", **env)

    def base_motion(self, preset: str) -> str:
        """The motion model of ``preset`` + train_env + eval.env (what a scenario with motion None flies)."""
        return self.eval_env_config(Scenario(preset, self.winds[0], self.speeds[0])).motion

    def motion_of(self, preset: str, motion: str) -> Optional[str]:
        """A Scenario's motion field for ``motion`` on ``preset``: None for the base motion."""
        return None if motion == self.base_motion(preset) else motion

    def eval_motions(self, preset: str) -> list:
        """The Scenario motion fields of ``eval.motions`` on ``preset`` ([None]: the base motion only)."""
        return list(dict.fromkeys(self.motion_of(preset, m) for m in self.motions)) if self.motions else [None]

    def ref_motion_of(self, preset: str) -> Optional[str]:
        """The Scenario motion field of the reference motion on ``preset``."""
        return None if self.ref_motion is None else self.motion_of(preset, self.ref_motion)

    def base_noise(self, key: str, preset: Optional[str] = None) -> float:
        """The value of a noise key (m, m/s or steps) in the reference scenario of ``preset`` (the preset +
        train_env + eval.env value); without a preset, the train_env / eval.env value (default 0)."""
        if preset is None:
            return float({**self.train_env, **self.eval_env}.get(key, 0.0))
        return float(getattr(self.eval_env_config(self.ref_scenario(preset)), key))

    def grid(self, preset: str, motion: Optional[str] = "all") -> list[Scenario]:
        """The main evaluation grid of ``preset``: every motion (or the one Scenario motion field given)
        x wind type x mean speed (m/s)."""
        motions = self.eval_motions(preset) if motion == "all" else [motion]
        return [Scenario(preset, w, v, motion=m) for m in motions for w in self.winds for v in self.speeds]

    def ref_scenario(self, preset: str) -> Scenario:
        """The reference scenario of ``preset``: reference wind, speed and motion."""
        return Scenario(preset, self.ref_wind, self.ref_speed, motion=self.ref_motion_of(preset))

    def ref_scenarios(self, preset: str) -> list[Scenario]:
        """Every evaluated wind at the reference speed and motion (cross-size, cross-wind)."""
        m = self.ref_motion_of(preset)
        return [Scenario(preset, w, self.ref_speed, motion=m) for w in self.winds]

    def noise_scenario(self, preset: str, key: str, value: float) -> Scenario:
        """The reference scenario with noise key ``key`` (a ``generalisation.noise`` key) at ``value``; the
        plain reference scenario when ``value`` is its own value."""
        ref = self.ref_scenario(preset)
        if value == self.base_noise(key, preset):
            return ref
        if key in NOISE_KEYS:
            return dataclasses.replace(ref, **{key: float(value)})
        return dataclasses.replace(ref, overrides=((key, int(value) if key in INTEGER_SWEEP_KEYS else float(value)),))

    def noise_scenarios(self, preset: str, key: Optional[str] = None) -> list[Scenario]:
        """The reference scenario, then each value of each ``generalisation.noise`` key (or of ``key`` only),
        the other keys at their reference value (without repeats)."""
        out = [self.ref_scenario(preset)]
        for k in ([key] if key else list(self.noise)):
            out += [self.noise_scenario(preset, k, v) for v in self.noise.get(k, [])]
        return list(dict.fromkeys(out))

    def consensus_presets(self) -> list:
        """The presets of the consensus sweep."""
        return list(self.consensus.get("presets", [])) if self.consensus else []

    def consensus_scenarios(self, preset: str, comm_range: Optional[float] = None) -> list[tuple]:
        """[(rounds, Scenario)] of the consensus sweep at ``comm_range`` (m; None: the first): the reference
        scenario with consensus_rounds and comm_range set; ``exact`` (the exact mean) ignores the range."""
        if not self.consensus:
            return []
        ref = self.ref_scenario(preset)
        base = self.eval_env_config(ref)
        r = float(self.consensus["comm_range"][0] if comm_range is None else comm_range)
        out = []
        for k in self.consensus["rounds"]:
            rounds = None if k == EXACT else int(k)
            ov = {}
            if rounds != base.consensus_rounds:
                ov["consensus_rounds"] = rounds
            if rounds is not None and r != base.comm_range:
                ov["comm_range"] = r
            out.append((k, dataclasses.replace(ref, overrides=tuple(sorted(ov.items())))))
        return out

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
            data = read_yaml_mapping(find_config(path, "experiment"), what="experiment config")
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
    presets = _list("presets", data["presets"], preset_names())
    seeds = _list("seeds", data["seeds"])
    for s in seeds:
        check_seed(s, "seeds[]", SB3_MAX_SEED, none_ok=False)  # (an experiment's seeds also seed its SB3 runs)
    threads = _int("torch_threads", data.get("torch_threads", 1), 1)
    base_configs = Path(data.get("base_configs") or _default_base_configs())
    variants = _variants(data.get("variants"), presets, seeds, base_configs)
    if not algos and not fixed and not variants:
        raise ValueError(f"algos, variants and fixed_policies are all empty: nothing to compare; allowed algos: "
                         f"{', '.join(ALGOS)}; fixed_policies: {', '.join(FIXED_POLICIES)}")
    learned = algos + list(variants)
    fixed_presets = _mapping("fixed_presets", data.get("fixed_presets"), fixed)
    for f, ps in fixed_presets.items():
        fixed_presets[f] = _list(f"fixed_presets.{f}", ps, presets)

    train_env = _mapping("train_env", data.get("train_env"), [f for f in FIELD_NAMES])
    if "preset" in (data.get("train_env") or {}):
        raise ValueError("train_env must not set 'preset': the presets key gives the swarm sizes")
    for p in presets:
        try:
            load_env_config(p, **copy.deepcopy(train_env))
        except ValueError as e:
            raise ValueError(f"train_env on {p}: {e}") from None
    budget = {a: v for a, v in _mapping("train_budget", data.get("train_budget"), ALGOS).items()
              if v is not None}  # null drops an entry (e.g. --set train_budget.ppo=null with ppo left out of algos)
    for a, v in budget.items():
        budget[a] = _mapping(f"train_budget.{a}", v)
        if a not in algos and a != CROSS_WIND_ALGO:
            raise ValueError(f"train_budget.{a}: {a} is not in algos {algos} (drop its budget with --set "
                             f"train_budget.{a}=null; a variant's budget is variants.<name>.train)")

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
    motions = _list("eval.motions", ev["motions"], EVAL_MOTIONS) if "motions" in ev else []
    motion_params = _mapping("eval.motion_params", ev.get("motion_params"), sorted(MOTION_MODELS))
    for m, v in motion_params.items():
        motion_params[m] = _mapping(f"eval.motion_params.{m}", v)

    gen = _mapping("generalisation", data.get("generalisation"), GEN_KEYS)
    ref_wind = gen.get("wind", "dryden" if "dryden" in winds else winds[0])
    if ref_wind not in winds:
        raise ValueError(f"generalisation.wind {ref_wind!r} must be one of eval.winds; allowed: {', '.join(winds)}")
    ref_speed = gen.get("speed", sorted(speeds)[(len(speeds) - 1) // 2])
    if not isinstance(ref_speed, (int, float)) or float(ref_speed) not in speeds:
        raise ValueError(f"generalisation.speed {ref_speed!r} must be one of eval.speeds; allowed: "
                         f"{', '.join(f'{v:g}' for v in speeds)}")
    ref_speed = float(ref_speed)
    ref_motion = gen.get("motion", motions[0] if motions else None)
    if ref_motion is not None and ref_motion not in (motions or [ref_motion]):
        raise ValueError(f"generalisation.motion {ref_motion!r} must be one of eval.motions; allowed: {', '.join(motions)}")
    if ref_motion is not None and ref_motion not in EVAL_MOTIONS:
        raise ValueError(f"unknown generalisation.motion {ref_motion!r}; allowed: {', '.join(EVAL_MOTIONS)}")

    cross_size = gen.get("cross_size", False)
    groups = _cross_size_groups(cross_size, presets)
    mappo_like = [n for n in learned if (n if n in algos else variants[n].algo) in CROSS_SIZE_ALGOS]
    cs_policies = []
    if groups and not mappo_like:
        raise ValueError(f"generalisation.cross_size needs a learned policy of algo {CROSS_WIND_ALGO} (in algos or "
                         f"variants), got {learned}")
    if groups:
        cs_policies = _list("generalisation.cross_size_policies", gen.get("cross_size_policies", mappo_like), mappo_like)
        if train_env.get("agent_id") or eval_env.get("agent_id") or any(
                variants[n].env.get("agent_id") for n in cs_policies if n in variants):
            raise ValueError("generalisation.cross_size needs agent_id false (the one-hot id fixes N)")
    elif "cross_size_policies" in gen:
        raise ValueError("generalisation.cross_size_policies needs generalisation.cross_size")
    cross_size = bool(groups)
    cross_wind = _cross_wind(gen.get("cross_wind"), presets, learned, algos, variants, seeds)
    noise = _mapping("generalisation.noise", gen.get("noise"), list(NOISE_SWEEP_KEYS))
    for k, v in noise.items():
        noise[k] = _numbers(f"generalisation.noise.{k}", v)
        if k in INTEGER_SWEEP_KEYS and any(x != int(x) for x in noise[k]):
            raise ValueError(f"generalisation.noise.{k} must hold integers >= 0 (steps), got {v!r}")
    default_np = [p for p in ("mappo", "ppo_la", "phase_rule") if p in algos + fixed]
    noise_policies = _list("generalisation.noise_policies", gen.get("noise_policies", default_np), learned + fixed,
                           allow_empty=True)

    pv = _mapping("paper_values", data.get("paper_values"), PAPER_KEYS)
    paper_swarms = _int("paper_values.swarms", pv.get("swarms", 20), 0)
    paper_seed = _int("paper_values.seed", pv.get("seed", 2025), 0)

    exp = Experiment(name=name, algos=algos, fixed_policies=fixed, presets=presets, seeds=seeds, torch_threads=threads,
                     base_configs=base_configs, train_env=train_env, train_budget=budget, episodes=episodes,
                     winds=winds, speeds=speeds, refined_episodes=refined_episodes, eval_seed=eval_seed,
                     wind_params=wind_params, refined_sampler=refined_sampler, eval_env=eval_env, ref_wind=ref_wind,
                     ref_speed=ref_speed, cross_size=cross_size, cross_wind=cross_wind, noise=noise,
                     noise_policies=noise_policies, paper_swarms=paper_swarms, paper_seed=paper_seed, raw=data,
                     variants=variants, motions=motions, motion_params=motion_params, ref_motion=ref_motion,
                     cross_size_groups=groups, cross_size_policies=cs_policies, fixed_presets=fixed_presets)
    exp.consensus = _consensus(gen.get("consensus"), exp)
    for p in presets:
        if exp.base_motion(p) in TRAINING_MOTIONS:
            raise ValueError(f"the evaluation motion of {p} (train_env / eval.env) is {exp.base_motion(p)!r}, a training "
                             f"motion; set eval.env.motion to one of {', '.join(EVAL_MOTIONS)} (or put motion: "
                             f"{exp.base_motion(p)} in a variant's env, which shapes its training only)")
    # build every env and training config now: a bad value fails before hours of training
    for p in presets:
        names = [n for n in learned + fixed if exp.on_preset(n, p)]
        checks = [(n, sc) for n in names for sc in exp.grid(p)]
        checks += [(n, sc) for n in noise_policies if exp.on_preset(n, p) for sc in exp.noise_scenarios(p)]
        if p in exp.consensus_presets():
            checks += [(n, sc) for n in exp.consensus["policies"] if exp.on_preset(n, p)
                       for r in exp.consensus["comm_range"] for _, sc in exp.consensus_scenarios(p, r)]
        for n, sc in dict.fromkeys(checks):
            try:
                exp.eval_env_config(sc, n)
            except ValueError as e:
                where = (f"variants.{n}.env" if n in variants else
                         f"eval.env / eval.wind_params.{sc.wind}" + (f" / eval.motion_params.{sc.motion}" if sc.motion else ""))
                raise ValueError(f"evaluation scenario {sc.label} of {n} ({where}): {e}") from None
    for spec in exp.runs():
        exp.train_config(spec, Path("out") / name)
    return exp


def _variants(value, presets: list, seeds: list, base_configs: Path) -> dict:
    """{name: Variant} of the ``variants`` mapping (see the module docstring)."""
    out = {}
    for name, v in _mapping("variants", value).items():
        where = f"variants.{name}"
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.]+", name):
            raise ValueError(f"{where}: a variant name must be letters, digits, '_', '.' (no '-'), got {name!r}")
        if name in ALGOS or name in FIXED_POLICIES:
            raise ValueError(f"{where}: {name!r} is an algorithm or fixed-policy name; choose another variant name")
        v = _mapping(where, v, VARIANT_KEYS)
        cfg = v.get("config")
        if "algo" not in v and cfg is None:
            raise ValueError(f"{where} needs algo (one of {', '.join(ALGOS)}) or config (a base config file stem)")
        vp = _list(f"{where}.presets", v.get("presets", presets), presets)
        algo = v.get("algo")
        if algo is None:  # the base config's own algo
            stem = cfg if isinstance(cfg, str) else next(iter(_mapping(f"{where}.config", cfg).values()), "")
            path = base_configs / (f"{stem}-{vp[0]}.yaml" if isinstance(cfg, str) else f"{stem}.yaml")
            if not path.is_file():
                raise ValueError(f"{where}: no base training config {path} (base_configs: {base_configs})")
            algo = read_yaml_mapping(path, what="training config").get("algo")
        if algo not in ALGOS:
            raise ValueError(f"unknown {where}.algo {algo!r}; allowed: {', '.join(ALGOS)}")
        if cfg is None or isinstance(cfg, str):
            stem = cfg or algo
            if not re.fullmatch(r"[A-Za-z0-9_.-]+", stem):
                raise ValueError(f"{where}.config must be a file stem (letters, digits, '-', '_', '.'), got {stem!r}")
            config = {p: f"{stem}-{p}" for p in vp}
        else:
            config = _mapping(f"{where}.config", cfg, presets)
            lacking = [p for p in vp if p not in config]
            if lacking:
                raise ValueError(f"{where}.config has no file stem for preset(s) {lacking}")
            for p, stem in config.items():
                if not isinstance(stem, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", stem):
                    raise ValueError(f"{where}.config.{p} must be a file stem such as ppo-paper-8, got {stem!r}")
        env = _mapping(f"{where}.env", v.get("env"), [f for f in FIELD_NAMES if f != "preset"])
        train = _mapping(f"{where}.train", v.get("train"))
        preset_train = _mapping(f"{where}.preset_train", v.get("preset_train"), vp)
        for p, t in preset_train.items():
            preset_train[p] = _mapping(f"{where}.preset_train.{p}", t)
        vs = v.get("seeds", seeds)
        if isinstance(vs, dict):
            per = {p: list(_list(f"{where}.seeds.{p}", s)) for p, s in _mapping(f"{where}.seeds", vs, vp).items()}
        else:
            per = {p: list(_list(f"{where}.seeds", vs)) for p in vp}
        for p, ss in per.items():
            for s in ss:
                _int(f"{where}.seeds[]", s, 0)
        out[name] = Variant(name, algo, config, env, train, {p: ss for p, ss in per.items() if p in vp}, preset_train)
    return out


def _cross_size_groups(value, presets: list) -> list:
    """The preset groups of ``generalisation.cross_size`` (true: every preset, one group; false: none)."""
    if value is False or value is None:
        return []
    if value is True:
        if len(presets) < 2:
            raise ValueError(f"generalisation.cross_size needs at least two presets, got {presets}")
        return [list(presets)]
    if not isinstance(value, list) or not value:
        raise ValueError(f"generalisation.cross_size must be true, false or a list of preset groups such as "
                         f"[[paper-8, paper-16]], got {value!r}")
    groups = []
    for g in value:
        g = _list("generalisation.cross_size[]", g, presets)
        if len(g) < 2:
            raise ValueError(f"generalisation.cross_size: each group needs at least two presets, got {g}")
        groups.append(g)
    return groups


def _cross_wind(cw, presets: list, learned: list, algos: list, variants: dict, seeds: list) -> dict:
    """The ``generalisation.cross_wind`` mapping: winds, presets, seeds and the policy retrained per wind."""
    if cw in (None, [], {}):
        return {}
    basic_winds = sorted(set(WIND_MODELS) - {"random", "random_schedule", "schedule"})
    if isinstance(cw, list):
        cw = {"winds": cw}
    cw = _mapping("generalisation.cross_wind", cw, CROSS_WIND_KEYS)
    policy = cw.get("policy", CROSS_WIND_ALGO)
    if policy not in learned:
        raise ValueError(f"generalisation.cross_wind needs {policy} in algos or variants, got {learned}")
    out = {"winds": _list("generalisation.cross_wind.winds", cw.get("winds"), basic_winds),
           "presets": _list("generalisation.cross_wind.presets", cw.get("presets", presets), presets)}
    own = (lambda p: variants[policy].seeds.get(p, [])) if policy in variants else (lambda p: seeds)
    common = [s for s in own(out["presets"][0]) if all(s in own(p) for p in out["presets"])]
    out["seeds"] = _list("generalisation.cross_wind.seeds", cw.get("seeds", common), common)
    out["policy"] = policy
    return out


def _consensus(value, exp: Experiment) -> dict:
    """The ``generalisation.consensus`` sweep (validated against the experiment's policies)."""
    if value in (None, {}):
        return {}
    c = _mapping("generalisation.consensus", value, CONSENSUS_KEYS)
    for k in ("rounds", "comm_range", "policies"):
        if k not in c:
            raise ValueError(f"generalisation.consensus needs {k}; keys: {', '.join(CONSENSUS_KEYS)}")
    rounds = _list("generalisation.consensus.rounds", c["rounds"])
    for r in rounds:
        if r != EXACT and not (isinstance(r, int) and not isinstance(r, bool) and r >= 0):
            raise ValueError(f"generalisation.consensus.rounds must hold integers >= 0 or '{EXACT}' (the exact mean), "
                             f"got {r!r}")
    ranges = _numbers("generalisation.consensus.comm_range", c["comm_range"])
    if any(r <= 0 for r in ranges):
        raise ValueError(f"generalisation.consensus.comm_range must hold numbers > 0 (m), got {c['comm_range']!r}")
    names = exp.learned() + exp.fixed_policies
    policies = _list("generalisation.consensus.policies", c["policies"], names)
    centralised = [n for n in exp.learned() if exp.algo_of(n) in CENTRALISED_ALGOS]
    default_refs = centralised + [f for f in ("oracle", "clairvoyant") if f in exp.fixed_policies]
    refs = _list("generalisation.consensus.references", c.get("references", default_refs), names, allow_empty=True)
    cpresets = _list("generalisation.consensus.presets", c.get("presets", exp.presets), exp.presets)
    for n in policies:
        for p in cpresets:
            if exp.on_preset(n, p) and exp.eval_env_config(exp.ref_scenario(p), n).shared != "phasor":
                raise ValueError(f"generalisation.consensus.policies: {n} is evaluated with shared: "
                                 f"{exp.eval_env_config(exp.ref_scenario(p), n).shared} on {p}; the sweep needs "
                                 f"policies that read the shared phasor ({', '.join(PHASOR_POLICIES)} or a variant "
                                 f"with env: {{shared: phasor}})")
    return {"rounds": rounds, "comm_range": ranges, "policies": policies, "references": refs, "presets": cpresets}
