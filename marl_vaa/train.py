"""``marl-vaa train``: train one algorithm from a YAML config into a run directory.

    marl-vaa train --config configs/mappo-paper-8.yaml [--set train.lr=0.001 ...] [--resume RUN_DIR]

A training config is YAML with keys ``algo`` (mappo, ppo_la, ppo, ddpg, sac, dqn), ``seed``,
``run_dir``, ``env`` (EnvConfig fields plus ``preset``), ``train`` (the algorithm's
hyperparameters) and ``checkpoint_every`` (updates). The run directory holds the resolved
config, the code version, TensorBoard logs (``tb/``), ``progress.csv`` (the learning curve),
``checkpoints/latest.pt`` (written atomically every ``checkpoint_every`` updates, at the end and
on Ctrl-C) and the final policy ``policy.pt``. ``--resume RUN_DIR`` continues a recurrent-PPO run
from its last checkpoint exactly as if it had never stopped (same parameters at the end on CPU).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Union

import torch
import yaml

from .algos.ppo import PPOConfig
from .algos.registry import ALGOS, RECURRENT_ALGOS, SB3_ALGOS
from .config import EnvConfig, load_env_config
from .resources import CONFIGS, bundled_path, find_config
from .runio import atomic_torch_save, code_version, torch_load, write_csv, write_yaml
from .yaml_input import apply_sets, read_yaml_mapping

TOP_KEYS = ("algo", "seed", "run_dir", "env", "train", "checkpoint_every", "torch_threads")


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
    torch_threads: Optional[int] = None
    _env: Optional[EnvConfig] = field(default=None, init=False, repr=False, compare=False)
    _hyper: Any = field(default=None, init=False, repr=False, compare=False)

    def validate(self) -> "TrainConfig":
        """Check every field and parse ``env`` and ``train``; ValueError names the bad field and what is allowed."""
        if not isinstance(self.algo, str) or self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; allowed: {', '.join(ALGOS)}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        if not isinstance(self.checkpoint_every, int) or isinstance(self.checkpoint_every, bool) or self.checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be an integer >= 1 (updates), got {self.checkpoint_every!r}")
        if self.torch_threads is not None and (not isinstance(self.torch_threads, int) or
                                               isinstance(self.torch_threads, bool) or self.torch_threads < 1):
            raise ValueError(f"torch_threads must be an integer >= 1 or null (torch's default), got {self.torch_threads!r}")
        if self.run_dir is not None and (not isinstance(self.run_dir, (str, Path)) or not str(self.run_dir).strip()):
            raise ValueError(f"run_dir must be a folder path (a string) or null (runs/<algo>-<preset>-s<seed>), "
                             f"got {self.run_dir!r}")
        for name in ("env", "train"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a mapping of settings, got {getattr(self, name)!r}")
        env = dict(self.env)
        self._env = load_env_config(env.pop("preset", None), **env)
        self._hyper = self._parse_ppo() if self.algo in RECURRENT_ALGOS else self._parse_sb3()
        return self

    def _parse_ppo(self) -> PPOConfig:
        names = {f.name for f in dataclasses.fields(PPOConfig)} - {"wiring"}
        unknown = sorted(set(self.train) - names)
        if unknown:
            raise ValueError(f"unknown {self.algo} hyperparameter(s) {unknown}; allowed: {', '.join(sorted(names))}")
        return PPOConfig(wiring=self.algo, **self.train).validate()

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

    def ppo_config(self) -> PPOConfig:
        """The recurrent-PPO hyperparameters (``PPOConfig``) of a mappo / ppo_la run."""
        if self.algo not in RECURRENT_ALGOS:
            raise ValueError(f"{self.algo} is not a recurrent PPO algorithm ({', '.join(RECURRENT_ALGOS)})")
        return self._parsed()[1]

    def sb3_settings(self) -> SB3Settings:
        """The run size and SB3 constructor arguments of an SB3 run."""
        if self.algo not in SB3_ALGOS:
            raise ValueError(f"{self.algo} is not a Stable-Baselines3 algorithm ({', '.join(SB3_ALGOS)})")
        return self._parsed()[1]

    def resolved_run_dir(self) -> Path:
        if self.run_dir:
            return Path(self.run_dir)
        return Path("runs") / f"{self.algo}-{self.env.get('preset', 'custom')}-s{self.seed}"

    def to_dict(self) -> dict:
        """The config as written (plain data: ``env`` and ``train`` as given)."""
        return {k: copy.deepcopy(getattr(self, k)) for k in TOP_KEYS}


def read_config_dir() -> Path:
    """The bundled ``configs/`` folder (training configs and ``experiments/``), from any directory."""
    return bundled_path(CONFIGS)


def load_train_config(path: Optional[Union[str, Path]] = None, sets: Optional[list[str]] = None,
                      data: Optional[dict] = None) -> TrainConfig:
    """Read a training YAML (or ``data``), apply ``--set key=value`` overrides, validate.

    ``path`` may also name a bundled config (``configs/mappo-paper-8.yaml`` from any directory).
    Raises ValueError (one line naming the field or file) or FileNotFoundError."""
    if data is None:
        if path is None:
            raise ValueError("a training config path is required (--config FILE)")
        data = read_yaml_mapping(find_config(path), what="training config")
    elif not isinstance(data, dict):
        raise ValueError(f"a training config must be a mapping, got {type(data).__name__}")
    data = apply_sets(data, sets)
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ValueError(f"unknown training-config key(s) {unknown}; allowed: {', '.join(TOP_KEYS)}")
    if "algo" not in data:
        raise ValueError(f"training config needs 'algo'; allowed: {', '.join(ALGOS)}")
    return TrainConfig(**data).validate()


# ---------------------------------------------------------------------- recurrent PPO
def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="step", disable=not enabled, dynamic_ncols=True, leave=True)


def train_recurrent(tc: TrainConfig, run_dir: Path, resume: bool = False, progress: bool = True,
                    stop_after_updates: Optional[int] = None) -> Path:
    """Train MAPPO or PPO-LA. Returns the policy path. ``stop_after_updates`` simulates an interruption."""
    from torch.utils.tensorboard import SummaryWriter

    from .algos.policies import save_policy
    from .algos.ppo import RecurrentPPO
    from .envs.vector import SwarmVectorEnv

    cfg = tc.ppo_config()
    env_cfg = tc.env_config()
    ckpt_path = run_dir / "checkpoints" / "latest.pt"
    env = SwarmVectorEnv(env_cfg, num_envs=cfg.num_envs, seed=tc.seed)
    trainer = RecurrentPPO(env, cfg, seed=tc.seed)
    elapsed, rows = 0.0, []
    if resume:
        if not ckpt_path.exists():
            raise FileNotFoundError(f"--resume {run_dir}: no checkpoint at {ckpt_path}")
        ck = torch_load(ckpt_path, map_location=env.device)
        trainer.load_state_dict(ck["trainer"])
        elapsed, rows = ck["wall_time_s"], ck["progress"]
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=trainer.global_step if resume else None)

    def checkpoint() -> None:
        atomic_torch_save({"trainer": trainer.state_dict(), "wall_time_s": elapsed, "progress": rows,
                           "config": tc.to_dict()}, ckpt_path)
        write_csv(run_dir / "progress.csv", rows)

    bar = _progress_bar(cfg.total_env_steps, trainer.global_step, progress)
    t0 = time.perf_counter() - elapsed
    done_updates = 0
    interrupted = False
    try:
        while trainer.global_step < cfg.total_env_steps and elapsed < cfg.max_wall_time_s:
            if stop_after_updates is not None and done_updates >= stop_after_updates:
                break
            before = trainer.global_step
            st = trainer.update()
            done_updates += 1
            elapsed = time.perf_counter() - t0
            sps = trainer.global_step / max(elapsed, 1e-9)
            step = trainer.global_step
            row = {"update": trainer.updates, "env_steps": step, "wall_time_s": round(elapsed, 3), "SPS": sps}
            row.update({k: st[k] for k in ("episodic_return", "reward_mean", "D_dB", "M_dB", "static_D_dB",
                                            "oracle_D_dB", "recovery_fraction") if k in st})
            rows.append(row)
            if "episodic_return" in st:
                writer.add_scalar("charts/episodic_return", st["episodic_return"], step)
            writer.add_scalar("charts/SPS", sps, step)
            writer.add_scalar("charts/learning_rate", st["learning_rate"], step)
            writer.add_scalar("charts/reward_mean", st["reward_mean"], step)
            for k, v in st.items():
                if k.startswith("loss/"):
                    writer.add_scalar("losses/" + k[5:], v, step)
            for k in ("D_dB", "M_dB", "static_D_dB", "oracle_D_dB", "recovery_fraction"):
                if k in st and math.isfinite(st[k]):
                    writer.add_scalar(f"beam/{k}", st[k], step)
            bar.update(step - before)
            bar.set_postfix(SPS=f"{sps:.0f}", D=f"{st['D_dB']:.2f}dB", M=f"{st['M_dB']:.2f}dB")
            if trainer.updates % tc.checkpoint_every == 0:
                checkpoint()
    except KeyboardInterrupt:
        interrupted = True
        print(f"\ninterrupted: writing a checkpoint to {ckpt_path}; continue with --resume {run_dir}")
    finally:
        bar.close()
        elapsed = time.perf_counter() - t0
        checkpoint()
        writer.flush()
        writer.close()
    policy_path = run_dir / "policy.pt"
    finished = trainer.global_step >= cfg.total_env_steps or elapsed >= cfg.max_wall_time_s
    save_policy(trainer.net, policy_path, meta={"algo": tc.algo, "obs_dim": env.obs_dim, "env_steps": trainer.global_step,
                                                "wall_time_s": elapsed, "finished": finished and not interrupted,
                                                "env": env_cfg.to_dict(), "seed": tc.seed})
    if interrupted:
        raise SystemExit(130)
    return policy_path


def train(tc: TrainConfig, resume_dir: Optional[Path] = None, progress: bool = True) -> Path:
    """Train per ``tc`` (or resume ``resume_dir``); returns the final policy file."""
    if tc.torch_threads:
        torch.set_num_threads(int(tc.torch_threads))
    run_dir = Path(resume_dir) if resume_dir is not None else tc.resolved_run_dir()
    run_dir.mkdir(parents=True, exist_ok=True)
    resolved = tc.to_dict()
    resolved["env_resolved"] = tc.env_config().to_dict()
    if tc.algo in RECURRENT_ALGOS:
        resolved["train_resolved"] = dataclasses.asdict(tc.ppo_config())
    resolved["run_dir"] = str(run_dir)
    write_yaml(run_dir / "config.yaml", resolved)
    (run_dir / "code_version.txt").write_text(code_version() + "\n")
    if tc.algo in RECURRENT_ALGOS:
        return train_recurrent(tc, run_dir, resume=resume_dir is not None, progress=progress)
    try:
        from .algos.sb3_baselines import train_sb3
    except ImportError as e:  # SB3 is an optional extra
        raise SystemExit(f"marl-vaa train: algo {tc.algo!r} needs Stable-Baselines3 ({e}); "
                         'install it with pip install -e ".[baselines]"') from None

    sb3 = tc.sb3_settings()
    return Path(train_sb3(tc.algo, tc.env_config(), num_envs=sb3.num_envs, total_env_steps=sb3.total_env_steps,
                          seed=tc.seed, run_dir=run_dir, hyperparams=sb3.hyperparams,
                          max_wall_time_s=sb3.max_wall_time_s, tb_log=True))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa train", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", help="training YAML (configs/<algo>-<preset>.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override, dotted keys, YAML values: --set train.lr=0.001 --set env.wind=gust")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its last checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    try:
        if a.resume:
            saved = yaml.safe_load((Path(a.resume) / "config.yaml").read_text())
            data = {k: saved[k] for k in TOP_KEYS if k in saved}
            tc = load_train_config(data=data, sets=a.set)
            if tc.algo not in RECURRENT_ALGOS:
                raise ValueError(f"--resume supports {', '.join(RECURRENT_ALGOS)}; {tc.algo} runs restart (SB3 "
                                 "keeps no exact resumable state here)")
        else:
            tc = load_train_config(a.config, a.set)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"marl-vaa train: {e}")
    policy = train(tc, Path(a.resume) if a.resume else None, progress=not a.no_progress)
    print(f"policy written to {policy}")


if __name__ == "__main__":
    main()
