"""``marl-vaa train``: train one algorithm from a YAML config into a run directory.

    marl-vaa train --config configs/mappo-paper-8.yaml [--set train.lr=0.001 ...] [--overwrite]
    marl-vaa train --resume RUN_DIR [--set train.total_env_steps=...]

A training config is YAML with keys ``algo`` (mappo, ppo_la, beamgrad, ppo, ddpg, sac, dqn), ``seed``,
``run_dir``, ``env`` (EnvConfig fields plus ``preset``), ``train`` (the algorithm's
hyperparameters), ``checkpoint_every`` (updates) and ``torch_threads`` (default 1). The run
directory (``run_dir``, relative to the current directory) holds the resolved config, the code
version, TensorBoard logs (``tb/``), ``progress.csv`` (the learning curve),
``checkpoints/latest.pt`` and ``checkpoints/previous.pt`` (the one before it, the fallback when the
latest is damaged), with ``checkpoint_keep_every: n`` (env steps) also ``checkpoints/step-<env steps>.pt`` at the
first update boundary at or past every multiple of n, and the final policy ``policy.pt``. A directory that already
holds a run is refused unless ``--overwrite``. Checkpoints hold the trainer at an update boundary only (Ctrl-C
discards the unfinished update), so ``--resume RUN_DIR`` continues a recurrent-PPO run exactly as if
it had never stopped (same tensors at the end on CPU), and ``--branch CHECKPOINT --set run_dir=DIR`` starts a new
run in DIR from any checkpoint file (a kept one, or latest.pt), with the settings of ``BRANCH_CHANGEABLE`` free to
change (with none changed it continues exactly as the run it came from). Everything is validated before anything
is written.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import difflib
import io
import math
import shutil
import shlex
import string
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Union

import torch
import yaml

from .algos.ppo import PPOConfig, check_aux_frame
from .algos.registry import ALGOS, MODEL_BASED_ALGOS, RECURRENT_ALGOS, SB3_ALGOS
from .artifacts import (RUN_ARTEFACTS, DamagedFileError, atomic_write_bytes, check_folder, load_torch_file, run_meta,
                        note_code_version, read_checkpoint, write_checkpoint, read_progress, write_csv, write_yaml)
from .config import MAX_SEED, SB3_MAX_SEED, EnvConfig, check_seed, load_env_config
from .physics.beam import OFF_WEIGHT, SILENT_FRACTION
from .resources import CONFIGS, bundled_path, find_config
from .yaml_input import apply_sets, read_yaml_mapping

TOP_KEYS = ("algo", "seed", "run_dir", "env", "train", "checkpoint_every", "checkpoint_keep_every", "torch_threads")
#: what a run's saved config.yaml adds: derived from env / train, or where a branch started (ignored when read back)
RESOLVED_KEYS = ("env_resolved", "train_resolved", "branched_from")


@dataclass
class SB3Settings:
    """The ``train:`` block of an SB3 run, parsed: run size and the SB3 constructor arguments."""

    num_envs: int = 16  #: parallel swarms (dqn: copies of the parallel env)
    total_env_steps: int = 100_000  #: cap on swarm transitions
    max_wall_time_s: float = 840.0  #: cap on wall time (s)
    hyperparams: dict = field(default_factory=dict)  #: SB3 constructor arguments (sb3_baselines.allowed_hyperparams)


@dataclass
class TrainConfig:
    """A training run: algorithm, seed, environment, hyperparameters, where to write.

    ``env`` and ``train`` are the mappings as written in the YAML file (saved as such in the run's
    config.yaml); :meth:`validate` parses them once into an :class:`EnvConfig` (``env_config()``) and a
    ``PPOConfig`` (``ppo_config()``) or :class:`SB3Settings` (``sb3_settings()``).
    """

    algo: str
    seed: int = 0
    run_dir: Optional[str] = None
    env: dict = field(default_factory=lambda: {"preset": "paper-8"})
    train: dict = field(default_factory=dict)
    checkpoint_every: int = 10
    checkpoint_keep_every: Optional[int] = None  #: env steps; also keep checkpoints/step-<env steps>.pt each time
    torch_threads: Optional[int] = None
    _env: Optional[EnvConfig] = field(default=None, init=False, repr=False, compare=False)
    _hyper: Any = field(default=None, init=False, repr=False, compare=False)

    def validate(self) -> "TrainConfig":
        """Check every field and parse ``env`` and ``train``; ValueError names the bad field and what is allowed."""
        if not isinstance(self.algo, str) or self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; allowed: {', '.join(ALGOS)}")
        if self.algo in SB3_ALGOS:
            check_seed(self.seed, f"seed of an SB3 run ({self.algo})", SB3_MAX_SEED, none_ok=False)
        else:
            check_seed(self.seed, "seed", MAX_SEED, none_ok=False)
        if not isinstance(self.checkpoint_every, int) or isinstance(self.checkpoint_every, bool) or self.checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be an integer >= 1 (updates), got {self.checkpoint_every!r}")
        keep = self.checkpoint_keep_every
        if keep is not None and (not isinstance(keep, int) or isinstance(keep, bool) or keep < 1):
            raise ValueError(f"checkpoint_keep_every must be an integer >= 1 (env steps) or null (keep only latest.pt "
                             f"and previous.pt), got {keep!r}")
        if keep is not None and self.algo not in RECURRENT_ALGOS:
            raise ValueError(f"checkpoint_keep_every keeps checkpoints of {', '.join(RECURRENT_ALGOS)}; a {self.algo} "
                             f"run (SB3) keeps none: leave it null")
        if self.torch_threads is not None and (not isinstance(self.torch_threads, int) or
                                               isinstance(self.torch_threads, bool) or self.torch_threads < 1):
            raise ValueError(f"torch_threads must be an integer >= 1 or null (torch's default), got {self.torch_threads!r}")
        if self.run_dir is not None and (not isinstance(self.run_dir, (str, Path)) or not str(self.run_dir).strip()):
            raise ValueError(f"run_dir must be a folder path (a string) or null (runs/<algo>-<preset>-s<seed>), "
                             f"got {self.run_dir!r}")
        if self.run_dir is not None:
            try:
                names = {f for _, f, _, _ in string.Formatter().parse(str(self.run_dir)) if f is not None}
            except ValueError as e:
                raise ValueError(f"run_dir {str(self.run_dir)!r}: {e}; allowed placeholders: "
                                 f"{', '.join('{' + k + '}' for k in RUN_DIR_FIELDS)}") from None
            if names - set(RUN_DIR_FIELDS):
                raise ValueError(f"run_dir {str(self.run_dir)!r}: unknown placeholder(s) "
                                 f"{', '.join('{' + k + '}' for k in sorted(names - set(RUN_DIR_FIELDS)))}; allowed: "
                                 f"{', '.join('{' + k + '}' for k in RUN_DIR_FIELDS)}")
        for name in ("env", "train"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a mapping of settings, got {getattr(self, name)!r}")
        env = dict(self.env)
        self._env = load_env_config(env.pop("preset", None), **env)
        self._hyper = self._parse_ppo() if self.algo in RECURRENT_ALGOS else self._parse_sb3()
        if isinstance(self._hyper, PPOConfig):
            check_aux_frame(self._hyper, self._env)
        return self

    def _parse_ppo(self):
        if self.algo in MODEL_BASED_ALGOS:
            from .algos.beam_gradient import BeamGradConfig

            cls, names = BeamGradConfig, set(BeamGradConfig.keys())
        else:
            cls, names = PPOConfig, {f.name for f in dataclasses.fields(PPOConfig)} - {"wiring"}
        unknown = sorted(set(self.train) - names)
        if unknown:
            close = {k: [HYPER_ALIASES[k]] if HYPER_ALIASES.get(k) in names else difflib.get_close_matches(k, names, n=1)
                     for k in unknown}
            hint = "".join(f" (did you mean {c[0]!r} for {k!r}?)" for k, c in close.items() if c)
            raise ValueError(f"unknown {self.algo} hyperparameter(s) {unknown}{hint}; allowed: {', '.join(sorted(names))}")
        return (cls(**self.train) if cls is not PPOConfig else PPOConfig(wiring=self.algo, **self.train)).validate()

    def _parse_sb3(self) -> SB3Settings:
        try:
            from .algos.sb3_baselines import check_env_config, check_hyperparams
        except ImportError as e:  # SB3 is an optional extra
            raise ValueError(f"algo {self.algo!r} needs Stable-Baselines3 ({e}); install it with "
                             'pip install "marl-vaa[baselines]" (or pip install -e ".[baselines]" in a checkout)') from None
        check_hyperparams(self.algo, self.train)
        check_env_config(self.algo, self._env)
        hp = dict(self.train)
        run = {k: hp.pop(k) for k in ("num_envs", "total_env_steps", "max_wall_time_s") if k in hp}
        return SB3Settings(**run, hyperparams=hp)

    def _parsed(self):
        if self._env is None:
            self.validate()
        return self._env, self._hyper

    def env_config(self) -> EnvConfig:
        """The run's environment (parsed once by :meth:`validate`)."""
        return self._parsed()[0]

    def ppo_config(self):
        """The hyperparameters of a run of this project's own trainer: ``PPOConfig`` (mappo / ppo_la) or
        ``beam_gradient.BeamGradConfig`` (beamgrad)."""
        if self.algo not in RECURRENT_ALGOS:
            raise ValueError(f"{self.algo} is not a recurrent PPO algorithm ({', '.join(RECURRENT_ALGOS)})")
        return self._parsed()[1]

    def sb3_settings(self) -> SB3Settings:
        """The run size and SB3 constructor arguments of an SB3 run."""
        if self.algo not in SB3_ALGOS:
            raise ValueError(f"{self.algo} is not a Stable-Baselines3 algorithm ({', '.join(SB3_ALGOS)})")
        return self._parsed()[1]

    def resolved_run_dir(self) -> Path:
        """The run folder: ``run_dir`` with its placeholders {algo}, {preset} and {seed} filled in from this
        config (so ``--set seed=1`` moves a shipped config's run to its own folder), or
        runs/<algo>-<preset>-s<seed> when ``run_dir`` is null."""
        fields = {"algo": self.algo, "preset": self.env.get("preset", "custom"), "seed": self.seed}
        if self.run_dir:
            return Path(str(self.run_dir).format(**fields))
        return Path("runs") / "{algo}-{preset}-s{seed}".format(**fields)

    def to_dict(self) -> dict:
        """The config as written (plain data: ``env`` and ``train`` as given)."""
        return {k: copy.deepcopy(getattr(self, k)) for k in TOP_KEYS}


def read_config_dir() -> Path:
    """The bundled ``configs/`` folder (training configs and ``experiments/``), from any directory."""
    return bundled_path(CONFIGS)


def load_train_config(path: Optional[Union[str, Path]] = None, sets: Optional[list[str]] = None,
                      data: Optional[dict] = None) -> TrainConfig:
    """Read a training YAML (or ``data``), apply ``--set key=value`` overrides, validate.

    ``path`` may also name a bundled config (``configs/mappo-paper-8.yaml`` from any directory) or a run's
    saved ``config.yaml`` (to train that run again elsewhere: its ``*_resolved`` copies are ignored).
    Raises ValueError (one line naming the field or file) or FileNotFoundError."""
    if data is None:
        if path is None:
            raise ValueError("a training config path is required (--config FILE)")
        data = read_yaml_mapping(find_config(path, "training"), what="training config")
    elif not isinstance(data, dict):
        raise ValueError(f"a training config must be a mapping, got {type(data).__name__}")
    # a run's saved config.yaml also holds the resolved env / train it was derived into: derived, so ignored
    data = {k: v for k, v in apply_sets(data, sets).items() if k not in RESOLVED_KEYS}
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        hyper = {f.name for f in dataclasses.fields(PPOConfig)} | set(HYPER_ALIASES)
        hint = "".join(f" ({k} is a hyperparameter: train.{HYPER_ALIASES.get(k, k)})" for k in unknown if k in hyper)
        raise ValueError(f"unknown training-config key(s) {unknown}{hint}; allowed: {', '.join(TOP_KEYS)}")
    if "algo" not in data:
        raise ValueError(f"training config needs 'algo'; allowed: {', '.join(ALGOS)}")
    return TrainConfig(**data).validate()


# ---------------------------------------------------------------------- run directories
#: hyperparameter names of Stable-Baselines3 / CleanRL -> this trainer's (for the unknown-key hint)
HYPER_ALIASES = {"learning_rate": "lr", "n_epochs": "epochs", "update_epochs": "epochs", "n_steps": "rollout_steps",
                 "num_steps": "rollout_steps", "num_minibatches": "minibatches", "clip_range": "clip_coef",
                 "total_timesteps": "total_env_steps"}
#: placeholders a config's run_dir may hold, filled in by TrainConfig.resolved_run_dir
RUN_DIR_FIELDS = ("algo", "preset", "seed")
#: what ``--resume`` may change (everything else is held by the checkpoint: env state, networks, optimiser)
RESUME_CHANGEABLE = ("train.total_env_steps", "train.max_wall_time_s", "checkpoint_every", "checkpoint_keep_every",
                     "torch_threads", "run_dir")
#: what ``--branch`` may change besides: settings the trainer reads afresh at every update (M's weight is set from
#: the schedule at each update, and from the env's own ``sidelobe_weight`` without one; the env, the networks'
#: shapes and the optimiser's learning rate are held by the checkpoint), and the centred Beta's concentration
#: factor, which no parameter holds
BRANCH_CHANGEABLE = RESUME_CHANGEABLE[:-1] + tuple(
    f"train.{k}" for k in ("aux_phasor_until", "aux_phasor_pretrain", "aux_pretrain_minibatches",
                           "sidelobe_weight_schedule", "sidelobe_schedule_from", "prior_concentration", "ent_coef",
                           "vf_coef", "clip_coef", "value_clip", "max_grad_norm", "target_kl", "epochs", "minibatches",
                           "gamma", "gae_lambda")) + ("run_dir",)
#: torch threads per training process when the config sets none: at the quickstart's sizes one thread
#: is faster than two on a 2-core machine (docs/reliability.md), and several workers never oversubscribe
DEFAULT_TORCH_THREADS = 1

STOP_MESSAGES = {"env_steps": "env-step budget reached", "wall_time": "wall-time cap {cap:g} s",
                 "interrupted": "interrupted", "stop_after_updates": "stopped after the requested updates"}


class RunDirError(ValueError):
    """A run directory that cannot be used as asked (it holds another run, or its checkpoint does not fit)."""


def literal_run_dir(path: str | Path) -> str:
    """``path`` as a run_dir value that names exactly that folder (braces escaped, so no placeholder is filled
    in): for run directories built by the commands themselves from an output folder."""
    return str(path).replace("{", "{{").replace("}", "}}")


def existing_artefacts(run_dir: Path) -> list[str]:
    """The run artefacts (``artifacts.RUN_ARTEFACTS``) already present in ``run_dir``."""
    return [n for n in RUN_ARTEFACTS if (Path(run_dir) / n).exists()]


def claim_run_dir(run_dir: Path, overwrite: bool = False, check_only: bool = False) -> None:
    """Refuse a run directory that already holds a run unless ``overwrite`` (then remove the old run's
    artefacts, and only those; nothing is removed when ``check_only``)."""
    found = existing_artefacts(run_dir)
    if not found:
        return
    if not overwrite:
        raise RunDirError(f"{run_dir} already holds a run ({', '.join(found)}): continue it with --resume {run_dir}, "
                          f"replace it with --overwrite, or write elsewhere with --set run_dir=DIR")
    if check_only:
        return
    for n in found:
        p = Path(run_dir) / n
        shutil.rmtree(p) if p.is_dir() else p.unlink()


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def resume_changes(saved: dict, tc: Union[TrainConfig, dict], allowed: tuple = RESUME_CHANGEABLE) -> list[str]:
    """Dotted keys where ``tc`` (a config, or the saved mapping with the ``--set`` overrides applied, checked before
    the changed values are validated) differs from the saved run config ``saved`` and ``--resume`` (or, with
    ``allowed=BRANCH_CHANGEABLE``, ``--branch``) cannot follow."""
    new = tc.to_dict() if isinstance(tc, TrainConfig) else tc
    a, b = _flat({k: saved.get(k) for k in TOP_KEYS}), _flat({k: v for k, v in new.items() if k in TOP_KEYS})
    keys = sorted(set(a) | set(b))
    return [k for k in keys if a.get(k) != b.get(k) and not any(k == c or k.startswith(c + ".") for c in allowed)]


def check_resume(saved: dict, tc: Union[TrainConfig, dict]) -> None:
    """Raise RunDirError when ``--resume`` is asked to change what the checkpoint holds."""
    bad = resume_changes(saved, tc)
    if bad:
        raise RunDirError(f"--resume cannot change {', '.join(bad)} (the checkpoint holds the swarm, networks and "
                          f"optimiser of the saved config); allowed on resume: {', '.join(RESUME_CHANGEABLE[:-1])}. "
                          "Start a new run instead (--config ... --set run_dir=DIR)")


def check_branch(saved: dict, tc: Union[TrainConfig, dict]) -> None:
    """Raise RunDirError when ``--branch`` is asked to change what the checkpoint holds."""
    bad = resume_changes(saved, tc, BRANCH_CHANGEABLE)
    if bad:
        raise RunDirError(f"--branch cannot change {', '.join(bad)} (the checkpoint holds the swarm, networks and "
                          f"optimiser of the saved config); allowed on a branch: {', '.join(BRANCH_CHANGEABLE)}")


def kept_checkpoint_name(env_steps: int) -> str:
    """The file name of the checkpoint kept at ``env_steps`` (``checkpoint_keep_every``): step-<9 digits>.pt."""
    return f"step-{int(env_steps):09d}.pt"


def kept_checkpoints(run_dir: str | Path) -> list[Path]:
    """The kept checkpoints of a run (``checkpoints/step-*.pt``), oldest first."""
    return sorted((Path(run_dir) / "checkpoints").glob("step-*.pt"))


def read_branch_checkpoint(path: str | Path, map_location="cpu", what: str = "--branch") -> dict:
    """The checkpoint file ``--branch`` starts from (``what`` names the option in messages); ValueError (one line)
    for a folder, a missing or damaged file, or one without the saved config a branch needs."""
    path = Path(path)
    if path.is_dir():
        run = path.parent if path.name == "checkpoints" else path
        kept = [p.name for p in kept_checkpoints(run)]
        raise ValueError(f"{what} {path}: a folder; allowed: a checkpoint file, e.g. {run / 'checkpoints' / 'latest.pt'}"
                         + (f" or a kept one ({', '.join(kept)})" if kept else " (this run keeps no others: "
                            "checkpoint_keep_every)"))
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path}: no such checkpoint file")
    ck = load_torch_file(path, "checkpoint", map_location=map_location)
    if not isinstance(ck, dict) or "trainer" not in ck:
        raise DamagedFileError(f"{path} is not a marl-vaa training checkpoint (no trainer state)")
    if not isinstance(ck.get("config"), dict):
        raise ValueError(f"{path} holds no saved training config, which {what} needs")
    return ck


def checkpoint_policy(path: str | Path, device="cpu", deterministic: bool = True):
    """The evaluation policy of a training checkpoint file (a kept ``checkpoints/step-<env steps>.pt``, or
    ``latest.pt`` / ``previous.pt``): the trainer rebuilt from the checkpoint's saved config and state, its actor as
    the policy, with the meta data a run's policy.pt has (``finished`` False, ``checkpoint`` the file's path). The
    same weights as the policy.pt that ``--branch`` of the checkpoint at its own env steps writes. ``device``: the
    torch device it is rebuilt on (cpu, cuda, cuda:N)."""
    ck = read_branch_checkpoint(path, map_location=device, what="checkpoint")
    data = {k: v for k, v in ck["config"].items() if k in TOP_KEYS}
    if isinstance(data.get("env"), dict):  # rebuilt on ``device``, whichever device trained it
        data["env"] = {**data["env"], "device": str(torch.device(device))}
    tc = load_train_config(data=data)
    if tc.algo not in RECURRENT_ALGOS:
        raise ValueError(f"{path}: a {tc.algo} checkpoint; allowed: one of {', '.join(RECURRENT_ALGOS)}")
    cfg, env_cfg, env, trainer = _recurrent_parts(tc)
    try:
        trainer.load_state_dict(ck["trainer"])
    except (RuntimeError, KeyError, ValueError) as e:
        raise RunDirError(f"{path} does not fit its own saved config ({str(e).splitlines()[0][:160]})") from None
    from .algos.ppo import RecurrentPolicy

    policy = RecurrentPolicy(trainer.net.to(device), deterministic=deterministic)
    policy.meta = _policy_meta(tc, env, env_cfg, trainer.global_step, float(ck["wall_time_s"]), False,
                               f"checkpoint at update {trainer.updates}")
    policy.meta["checkpoint"] = str(Path(path).resolve())
    return policy


# ---------------------------------------------------------------------- recurrent PPO
def _progress_bar(total: int, initial: int, enabled: bool, desc: str = "train"):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit=" env steps", unit_scale=True, disable=not enabled,
                dynamic_ncols=True, leave=True, desc=desc, smoothing=0.1)


@dataclass(frozen=True)
class _Snapshot:
    """Trainer state at an update boundary: checkpoint bytes plus what they describe."""

    data: bytes
    rows: tuple
    updates: int
    env_steps: int
    wall_time_s: float


def _snapshot(trainer, tc: TrainConfig, rows: list, elapsed: float) -> _Snapshot:
    buf = io.BytesIO()
    torch.save({"trainer": trainer.state_dict(), "wall_time_s": elapsed, "progress": list(rows),
                "config": tc.to_dict()}, buf)
    return _Snapshot(buf.getvalue(), tuple(rows), trainer.updates, trainer.global_step, elapsed)


@dataclass
class RecurrentSetup:
    """A recurrent run ready to start: env, trainer (loaded from the checkpoint on resume), history."""

    cfg: object
    env_cfg: object
    env: object
    trainer: object
    elapsed: float = 0.0
    rows: list = field(default_factory=list)
    checkpoint: Optional[Path] = None


def _recurrent_parts(tc: TrainConfig) -> tuple:
    """(PPO config, env config, vector env, trainer) of a recurrent run as ``tc`` starts it."""
    from .algos.beam_gradient import BeamGradient
    from .algos.ppo import RecurrentPPO
    from .envs.vector import SwarmVectorEnv

    cfg = tc.ppo_config()
    env_cfg = tc.env_config()
    env = SwarmVectorEnv(env_cfg, num_envs=cfg.num_envs, seed=tc.seed)
    trainer = (BeamGradient if tc.algo in MODEL_BASED_ALGOS else RecurrentPPO)(env, cfg, seed=tc.seed)
    return cfg, env_cfg, env, trainer


def _policy_meta(tc: TrainConfig, env, env_cfg, env_steps: int, wall_time_s: float, finished: bool,
                 stop_reason: str) -> dict:
    """The meta data saved with a recurrent run's policy (policy.pt) at ``env_steps``."""
    return {"algo": tc.algo, "obs_dim": env.obs_dim, "env_steps": env_steps, "wall_time_s": wall_time_s,
            "finished": finished, "stop_reason": stop_reason, "env": env_cfg.to_dict(), "seed": tc.seed}


def prepare_recurrent(tc: TrainConfig, run_dir: Path, resume: bool = False, log=print,
                      branch: Optional[Path] = None) -> RecurrentSetup:
    """Build the env and trainer; on resume load the newest readable checkpoint (falling back to
    ``previous.pt`` when ``latest.pt`` is damaged), with ``branch`` the checkpoint file a branch starts from, and
    check it fits ``tc``. Writes nothing."""
    cfg, env_cfg, env, trainer = _recurrent_parts(tc)
    setup = RecurrentSetup(cfg, env_cfg, env, trainer)
    if branch is not None:
        ck, path = read_branch_checkpoint(branch, map_location=env.device), Path(branch)
        check_branch(ck["config"], tc)
    if resume:
        try:
            ck, path = read_checkpoint(Path(run_dir) / "checkpoints", map_location=env.device, log=log)
        except FileNotFoundError:
            raise FileNotFoundError(f"--resume {run_dir}: no checkpoint at {Path(run_dir) / 'checkpoints' / 'latest.pt'}") from None
        if isinstance(ck.get("config"), dict):
            check_resume(ck["config"], tc)
    if resume or branch is not None:
        try:
            trainer.load_state_dict(ck["trainer"])
        except (RuntimeError, KeyError, ValueError) as e:
            raise RunDirError(f"{path} does not fit this config ({str(e).splitlines()[0][:160]})") from None
        setup.elapsed, setup.rows, setup.checkpoint = float(ck["wall_time_s"]), list(ck["progress"]), path
    return setup


def silence_warning(algo: str, update: Optional[int], env_steps: int, off: float) -> str:
    """The one line a run prints the first time its policy switches off ``off`` (a share >= SILENT_FRACTION) of
    the UAVs (``progress.csv`` column ``off_fraction``): the recurrent learners' deterministic (mean) action at
    update ``update``; ``update=None``: an SB3 run's actions in training, up to ``env_steps``."""
    if update is None:
        return (f"{algo}: warning: by {env_steps:,} env steps its actions in training switch off {off:.0%} of the "
                f"UAVs (weight < {OFF_WEIGHT}): a policy like this leaves the swarm nearly silent and D near the "
                f"-30 dB floor (docs/training.md, 'A silent policy'); check it with marl-vaa evaluate")
    return (f"{algo}: warning: at update {update} ({env_steps:,} env steps) the policy's mean action switches off "
            f"{off:.0%} of the UAVs (weight < {OFF_WEIGHT}): evaluated like this the swarm is nearly silent and D "
            f"falls toward the -30 dB floor (docs/training.md, 'A silent policy')")


def train_recurrent(tc: TrainConfig, run_dir: Path, resume: bool = False, progress: bool = True,
                    stop_after_updates: Optional[int] = None, setup: Optional[RecurrentSetup] = None,
                    log=print) -> Path:
    """Train MAPPO or PPO-LA into ``run_dir``; returns the policy path.

    Stops at the env-step budget ``train.total_env_steps``, or at the safety cap
    ``train.max_wall_time_s`` (checked between updates), and says which. Checkpoints hold the trainer
    at an update boundary only: on Ctrl-C the unfinished update is discarded and the state after
    the last finished one is written, so ``--resume`` continues exactly (then SystemExit(130)).
    ``stop_after_updates`` ends the run early after that many updates (a clean stop, for tests)."""
    from torch.utils.tensorboard import SummaryWriter

    from .algos.policies import save_policy

    run_dir = Path(run_dir)
    s = setup if setup is not None else prepare_recurrent(tc, run_dir, resume=resume, log=log)
    cfg, env_cfg, trainer = s.cfg, s.env_cfg, s.trainer
    elapsed, rows = s.elapsed, list(s.rows)
    ck_dir = run_dir / "checkpoints"
    snap = _snapshot(trainer, tc, rows, elapsed)
    on_disk = trainer.updates if resume else -1
    # on resume, drop the events logged after the checkpoint (their updates are trained again); the
    # checkpoint's own update (step global_step) stays
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=trainer.global_step + 1 if resume else None)

    def write(sn: _Snapshot) -> None:
        write_checkpoint(sn.data, ck_dir)
        write_csv(run_dir / "progress.csv", list(sn.rows))

    bar = _progress_bar(cfg.total_env_steps, min(trainer.global_step, cfg.total_env_steps), progress, desc=tc.algo)
    t0 = time.perf_counter() - elapsed
    start_step, start_time = trainer.global_step, time.perf_counter()
    done_updates, reason, warned_silent = 0, None, False
    try:
        while True:
            if trainer.global_step >= cfg.total_env_steps:
                reason = "env_steps"
                break
            if elapsed >= cfg.max_wall_time_s:
                reason = "wall_time"
                break
            if stop_after_updates is not None and done_updates >= stop_after_updates:
                reason = "stop_after_updates"
                break
            before = trainer.global_step
            st = trainer.update()
            done_updates += 1
            elapsed = time.perf_counter() - t0
            sps = (trainer.global_step - start_step) / max(time.perf_counter() - start_time, 1e-9)
            step = trainer.global_step
            row = {"update": trainer.updates, "env_steps": step, "wall_time_s": round(elapsed, 3), "SPS": sps}
            row.update({k: st[k] for k in ("episodic_return", "reward_mean", "D_dB", "M_dB", "static_D_dB",
                                            "oracle_D_dB", "recovery_fraction", "sidelobe_weight", "off_fraction")
                        if k in st})
            row.update({k[5:]: st[k] for k in ("loss/entropy", "loss/approx_kl", "loss/explained_variance",
                                               "loss/action_std", "loss/model_reward", "loss/grad_norm",
                                               "loss/weight_std", "loss/aux_loss", "loss/aux_r2") if k in st})
            snap = _snapshot(trainer, tc, rows + [row], elapsed)  # the commit point of this update
            rows = list(snap.rows)
            if "episodic_return" in st:
                writer.add_scalar("charts/episodic_return", st["episodic_return"], step)
            writer.add_scalar("charts/SPS", sps, step)
            writer.add_scalar("charts/learning_rate", st["learning_rate"], step)
            writer.add_scalar("charts/reward_mean", st["reward_mean"], step)
            if "sidelobe_weight" in st:
                writer.add_scalar("charts/sidelobe_weight", st["sidelobe_weight"], step)
            if "off_fraction" in st:
                writer.add_scalar("policy/off_fraction", st["off_fraction"], step)
                # within aux_phasor_pretrain the actor is the rule on a predictor still being fitted: not yet a policy
                if (st["off_fraction"] >= SILENT_FRACTION and not warned_silent
                        and trainer.global_step > cfg.aux_phasor_pretrain):
                    warned_silent = True
                    log(silence_warning(tc.algo, trainer.updates, step, st["off_fraction"]))
            for k, v in st.items():
                if k.startswith("loss/"):
                    writer.add_scalar("losses/" + k[5:], v, step)
            for k in ("D_dB", "M_dB", "static_D_dB", "oracle_D_dB", "recovery_fraction"):
                if k in st and math.isfinite(st[k]):
                    writer.add_scalar(f"beam/{k}", st[k], step)
            bar.update(min(step, cfg.total_env_steps) - min(before, cfg.total_env_steps))
            bar.set_postfix_str(f"{sps:.0f} env-steps/s, D {st['D_dB']:.2f} dB, M {st['M_dB']:.2f} dB")
            keep = tc.checkpoint_keep_every
            if trainer.updates % tc.checkpoint_every == 0 or (keep and step // keep > before // keep):
                write(snap)  # latest.pt first: a kept checkpoint is never ahead of the one --resume reads
                on_disk = snap.updates
                if keep and step // keep > before // keep:
                    atomic_write_bytes(ck_dir / kept_checkpoint_name(step), snap.data)
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        bar.close()
    policy_path = run_dir / "policy.pt"
    if reason == "interrupted":  # the trainer may be mid-update: go back to the last update boundary
        trainer.load_state_dict(torch.load(io.BytesIO(snap.data), map_location=s.env.device, weights_only=False)["trainer"])
    if snap.updates != on_disk:
        write(snap)
    writer.flush()
    writer.close()
    finished = reason in ("env_steps", "wall_time")
    msg = STOP_MESSAGES[reason].format(cap=cfg.max_wall_time_s)
    if reason == "wall_time":
        msg += f" before the env-step budget ({snap.env_steps:,} of {cfg.total_env_steps:,} env steps)"
    save_policy(trainer.net, policy_path,
                meta=_policy_meta(tc, s.env, env_cfg, snap.env_steps, snap.wall_time_s, finished, msg))
    wall = time.perf_counter() - start_time
    rate = (snap.env_steps - start_step) / max(wall, 1e-9)
    log(f"{tc.algo}: stopped: {msg}; {snap.env_steps:,} env steps, {snap.updates} update{'' if snap.updates == 1 else 's'}, "
        f"{snap.wall_time_s:.0f} s, {rate:.0f} env-steps/s")
    if reason == "interrupted":
        log(f"interrupted: the unfinished update was discarded; checkpoint at update {snap.updates} "
            f"(env step {snap.env_steps:,}) in {ck_dir / 'latest.pt'}; continue with: marl-vaa train --resume {run_dir}")
        raise SystemExit(130)
    return policy_path


def train(tc: TrainConfig, resume_dir: Optional[Path] = None, progress: bool = True, overwrite: bool = False,
          log=print, branch: Optional[Path] = None) -> Path:
    """Train per ``tc`` (or resume ``resume_dir``, or start a new run from the checkpoint file ``branch``, whose
    saved config ``tc`` must match outside ``BRANCH_CHANGEABLE``); returns the final policy file.

    Everything is checked before anything is written: a run directory that already holds a run is
    refused unless ``overwrite`` (which removes that run's artefacts first); on resume or a branch the checkpoint
    must be readable and fit ``tc``. ``tc.torch_threads`` (default 1) threads per process."""
    torch.set_num_threads(int(tc.torch_threads or DEFAULT_TORCH_THREADS))
    run_dir = check_folder(Path(resume_dir) if resume_dir is not None else tc.resolved_run_dir(), "run_dir")
    resume = resume_dir is not None
    if branch is not None:
        if resume:
            raise ValueError("give either --resume RUN_DIR or --branch CHECKPOINT, not both")
        if tc.algo not in RECURRENT_ALGOS:
            raise RunDirError(f"--branch supports {', '.join(RECURRENT_ALGOS)}; a {tc.algo} run keeps no checkpoint (SB3)")
        source = Path(branch).resolve().parent
        source = source.parent if source.name == "checkpoints" else source
        if run_dir.resolve() == source:
            raise RunDirError(f"--branch writes a new run, and run_dir is the folder of the run it branches from "
                              f"({run_dir}): give it its own, --set run_dir=DIR")
    if resume and tc.algo not in RECURRENT_ALGOS:
        again = (f"marl-vaa train --config {shlex.quote(str(run_dir / 'config.yaml'))} --set "
                 f"{shlex.quote('run_dir=' + literal_run_dir(run_dir))} --overwrite")
        raise RunDirError(f"--resume supports {', '.join(RECURRENT_ALGOS)}; a {tc.algo} run keeps no exact resumable "
                          f"state (SB3): start it again with {again}")
    if not resume:
        claim_run_dir(run_dir, overwrite, check_only=True)
    setup = prepare_recurrent(tc, run_dir, resume=resume, log=log, branch=branch) if tc.algo in RECURRENT_ALGOS else None
    if branch is not None and setup.trainer.global_step > setup.cfg.total_env_steps:
        raise RunDirError(f"--branch {branch}: the checkpoint is at {setup.trainer.global_step:,} env steps, past the "
                          f"budget train.total_env_steps {setup.cfg.total_env_steps:,}; nothing written (to train on "
                          f"from there: --set train.total_env_steps=N with N > {setup.trainer.global_step:,}; N = "
                          f"{setup.trainer.global_step:,} writes the checkpoint's policy as a run of its own)")
    meta = run_meta(run_dir) if resume else {}
    if (resume and setup.trainer.global_step >= setup.cfg.total_env_steps and meta.get("finished")
            and meta.get("env_steps") == setup.trainer.global_step):  # (policy.pt is written after the last checkpoint)
        log(f"{tc.algo}: {run_dir} is already finished: {setup.trainer.global_step:,} env steps trained, budget "
            f"train.total_env_steps {setup.cfg.total_env_steps:,}; nothing written (to train it further: --resume "
            f"{run_dir} --set train.total_env_steps=N with N > {setup.trainer.global_step:,})")
        return run_dir / "policy.pt"
    resolved = tc.to_dict()
    resolved["env_resolved"] = tc.env_config().to_dict()
    if tc.algo in RECURRENT_ALGOS:
        resolved["train_resolved"] = dataclasses.asdict(tc.ppo_config())
    resolved["run_dir"] = literal_run_dir(run_dir)
    if branch is not None:
        resolved["branched_from"] = {"checkpoint": str(Path(branch).resolve()), "update": setup.trainer.updates,
                                     "env_steps": setup.trainer.global_step}
    elif resume and (run_dir / "config.yaml").is_file():
        saved = read_yaml_mapping(run_dir / "config.yaml", what="run config")
        if "branched_from" in saved:
            resolved["branched_from"] = saved["branched_from"]  # a resumed branch stays one
    if not resume:
        if overwrite and existing_artefacts(run_dir):
            kept = sorted(p.name for p in run_dir.iterdir() if p.name not in RUN_ARTEFACTS)
            log(f"--overwrite: removing the earlier run's {', '.join(existing_artefacts(run_dir))} from {run_dir}"
                + (f"; kept (not written by training, e.g. evaluations of the earlier policy): {', '.join(kept)}"
                   if kept else ""))
        claim_run_dir(run_dir, overwrite)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_yaml(run_dir / "config.yaml", resolved)
    note_code_version(run_dir)
    if setup is not None:
        policy = train_recurrent(tc, run_dir, resume=resume, progress=progress, setup=setup, log=log)
        if resume and (run_dir / "eval" / "summary.json").is_file():
            log(f"{run_dir / 'eval'} holds an evaluation of the policy before this resume: evaluate again with "
                f"marl-vaa evaluate {run_dir}")
        return policy
    try:
        from .algos.sb3_baselines import train_sb3
    except ImportError as e:  # SB3 is an optional extra
        raise SystemExit(f"marl-vaa train: algo {tc.algo!r} needs Stable-Baselines3 ({e}); "
                         'install it with pip install -e ".[baselines]"') from None

    sb3 = tc.sb3_settings()
    wall = sb3.max_wall_time_s
    try:
        path = Path(train_sb3(tc.algo, tc.env_config(), num_envs=sb3.num_envs, total_env_steps=sb3.total_env_steps,
                              seed=tc.seed, run_dir=run_dir, hyperparams=sb3.hyperparams,
                              max_wall_time_s=sb3.max_wall_time_s, tb_log=True, progress=progress))
    except KeyboardInterrupt:
        log(f"{tc.algo}: stopped: interrupted; SB3 runs keep no resumable state, so {run_dir} holds no policy: "
            "train again with --overwrite")
        raise SystemExit(130) from None
    meta = torch.load(path, map_location="cpu", weights_only=True).get("meta", {})
    silent = [r for r in read_progress(run_dir) if float(r.get("off_fraction") or 0.0) >= SILENT_FRACTION]
    if silent:
        log(silence_warning(tc.algo, None, int(silent[0]["env_steps"]), float(silent[0]["off_fraction"])))
    reason = {"env_steps": "env_steps", "wall_time": "wall_time"}.get(meta.get("stopped_by"), "env_steps")
    log(f"{tc.algo}: stopped: {STOP_MESSAGES[reason].format(cap=wall)}; {meta.get('env_steps', 0):,} env steps, "
        f"{meta.get('wall_time_s', 0.0):.0f} s")
    return path


HELP_EPILOG = """\
examples:
  marl-vaa train --config configs/mappo-paper-8.yaml
  marl-vaa train --config configs/mappo-paper-8.yaml --set train.lr=0.001 --set run_dir=runs/lr1e-3
  marl-vaa train --resume runs/mappo-paper-8-s0 --set train.total_env_steps=4000000
  marl-vaa train --config configs/mappo-realistic-16.yaml --set checkpoint_keep_every=200000
  marl-vaa train --branch runs/mappo-realistic-16-s0/checkpoints/step-000600000.pt \
      --set run_dir=runs/branch-600k --set train.ent_coef=0.0

The run directory is run_dir from the config (configs/*.yaml: runs/<algo>-<preset>-s<seed>, its
placeholders {algo}, {preset} and {seed} filled in after --set, so --set seed=1 writes runs/...-s1),
relative to the current directory. It holds config.yaml, code_version.txt (the package's git commit,
the torch and Python versions; one line more for each version a resumed run ran under), progress.csv (the
learning curve), tb/ (TensorBoard), checkpoints/latest.pt and previous.pt (with checkpoint_keep_every: n
env steps, also checkpoints/step-<env steps>.pt at every multiple of n), and policy.pt.
Training stops at train.total_env_steps (the budget; mappo and ppo_la finish the update that reaches
it, num_envs x rollout_steps env steps each; so does beamgrad) or at train.max_wall_time_s (a safety cap, checked
between updates) and prints which. Ctrl-C keeps the state after the last finished update,
so --resume continues exactly as if the run had not stopped (mappo, ppo_la and beamgrad; SB3 runs
keep no resumable state: --resume refuses them and names the command that trains one again).
--branch CHECKPOINT starts a new run (its own run_dir) from a checkpoint file of mappo, ppo_la or beamgrad: its
progress.csv holds the run's history up to that point, config.yaml records branched_from, and only the
settings the trainer reads afresh at every update may change (with none changed it continues exactly as the
run it came from)."""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa train", formatter_class=argparse.RawDescriptionHelpFormatter,
                                description="Train one algorithm (mappo, ppo_la, beamgrad, ppo, ddpg, sac, dqn) from a YAML "
                                            "config into a run directory.", epilog=HELP_EPILOG)
    p.add_argument("--config", metavar="FILE", help="training YAML, e.g. configs/mappo-paper-8.yaml "
                                                    "(required unless --resume is given; default: none)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value (dotted key, YAML value); repeatable, e.g. --set train.lr=0.001 "
                        "--set env.wind=gust (default: none)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its last checkpoint; with "
                   f"--set only {', '.join(RESUME_CHANGEABLE[:-1])} may change (default: start a new run)")
    p.add_argument("--branch", metavar="CHECKPOINT", help="start a new run (give it --set run_dir=DIR) from this "
                   "checkpoint file, e.g. RUN_DIR/checkpoints/step-000400000.pt; with --set only "
                   f"{', '.join(BRANCH_CHANGEABLE[:-1])} may change (default: none)")
    p.add_argument("--overwrite", action="store_true", help="replace the run already in the run directory "
                   "(default: refuse to write into a directory that holds a run)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar, only the final stop line "
                   "(default: a progress bar on the terminal)")
    a = p.parse_args(argv)
    try:
        if a.branch:
            if a.config or a.resume:
                raise ValueError("give --branch CHECKPOINT alone (a new run from its saved config, changed with --set), "
                                 "not with --config or --resume")
            data = {k: v for k, v in read_branch_checkpoint(a.branch)["config"].items() if k in TOP_KEYS}
            check_branch(data, apply_sets(data, a.set))  # a held key refused before its new value is validated
            tc = load_train_config(data=data, sets=a.set)
            check_branch(data, tc)
        elif a.resume:
            if a.config:
                raise ValueError("give either --config (a new run) or --resume RUN_DIR (its saved config), not both")
            if a.overwrite:
                raise ValueError("--overwrite starts a new run; it cannot be combined with --resume")
            if Path(a.resume).is_file():
                raise ValueError(f"--resume {a.resume}: a file; allowed: the run directory that holds it "
                                 f"(--resume {Path(a.resume).parent})")
            cfg_file = Path(a.resume) / "config.yaml"
            if not cfg_file.is_file():
                raise FileNotFoundError(f"--resume {a.resume}: no run there (no {cfg_file})")
            saved = read_yaml_mapping(cfg_file, what="run config")
            data = {k: saved[k] for k in TOP_KEYS if k in saved}
            check_resume(data, apply_sets(data, a.set))
            tc = load_train_config(data=data, sets=a.set)
            check_resume(data, tc)
        else:
            tc = load_train_config(a.config, a.set)
        old = Path(a.resume) / "policy.pt" if a.resume else None
        before = old.stat().st_mtime_ns if old is not None and old.is_file() else None
        policy = train(tc, Path(a.resume) if a.resume else None, progress=not a.no_progress, overwrite=a.overwrite,
                       branch=Path(a.branch) if a.branch else None)
    except (ValueError, FileNotFoundError, yaml.YAMLError) as e:
        raise SystemExit(f"marl-vaa train: {e}")
    except KeyboardInterrupt:
        raise SystemExit("marl-vaa train: interrupted before training started (no checkpoint written)") from None
    if before is None or policy.stat().st_mtime_ns != before:
        print(f"policy written to {policy}")


if __name__ == "__main__":
    main()
