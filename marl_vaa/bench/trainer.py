"""The recurrent trainer's env-steps/s against the core's, and learning curves of two PPO settings.

    python -m marl_vaa.bench.trainer speed --config configs/mappo-paper-16.yaml
    python -m marl_vaa.bench.trainer curves --config configs/mappo-paper-8.yaml --env-steps 128000 \\
        --setting before:epochs=10,minibatches=1,oracle_every=10 --setting after: --json out.json
    python -m marl_vaa.bench.trainer curves --config configs/mappo-paper-8.yaml --baseline old=old.json \\
        --setting after: --json out.json   # old.json: the same command run by an older commit

``speed`` times one ``RecurrentPPO.update()`` (rollout + learning, B x T env steps) against T steps
of a SwarmVectorEnv of the same config alone, interleaved in one process, and splits the trainer's
time into rollout, learning (with the LSTM forward + backward share from torch.profiler) and the
oracle sampled for logging. ``curves`` trains the same config and seed under each setting and
records the beam quality (D, M, reward) after every update, in env steps.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Optional

import torch

from .timing import interleaved, machine, set_threads, sync, timed


def _load(config: str, overrides: Optional[dict] = None, sets: Optional[list[str]] = None):
    from ..train import load_train_config

    tc = load_train_config(config, sets=sets)
    if overrides:  # train keys, and env keys as ``env.KEY``
        env = {k[len("env."):]: v for k, v in overrides.items() if k.startswith("env.")}
        tc.train = {**tc.train, **{k: v for k, v in overrides.items() if not k.startswith("env.")}}
        tc.env = {**tc.env, **env}
        tc.validate()
    return tc


def _build(tc, device=None):
    from ..algos.ppo import RecurrentPPO
    from ..envs.vector import SwarmVectorEnv

    cfg = tc.ppo_config()
    env_cfg = tc.env_config()
    env = SwarmVectorEnv(env_cfg, num_envs=cfg.num_envs, seed=tc.seed, device=device)
    return env_cfg, cfg, RecurrentPPO(env, cfg, seed=tc.seed)


def _lstm_share(trainer) -> float:
    """Fraction of one learning phase's operator time spent in the LSTM forward and backward kernels."""
    from torch.profiler import ProfilerActivity, profile

    storage, _ = trainer.rollout()
    acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if trainer.device.type == "cuda" else [])
    with profile(activities=acts) as prof:
        trainer.learn(storage)
        sync(trainer.device)
    ev = [e for e in prof.key_averages() if not e.key.startswith(("autograd::", "Optimizer", "ProfilerStep"))]
    attr = "self_device_time_total" if trainer.device.type == "cuda" else "self_cpu_time_total"
    total = sum(getattr(e, attr) for e in ev)
    rnn = sum(getattr(e, attr) for e in ev if "rnn" in e.key.lower() or "lstm" in e.key.lower())
    return rnn / total if total else float("nan")


def speed(config: str, overrides: Optional[dict] = None, repeats: int = 5, device=None, sets=None,
          profile_lstm: bool = True) -> dict:
    """Trainer vs core env-steps/s for one training config (same N, B, scenario), timed interleaved."""
    from ..envs.vector import SwarmVectorEnv

    tc = _load(config, overrides, sets)
    env_cfg, cfg, trainer = _build(tc, device)
    B, N, T = cfg.num_envs, env_cfg.n_uavs, cfg.rollout_steps
    core_env = SwarmVectorEnv(env_cfg, num_envs=B, seed=tc.seed, device=device)
    core_env.reset(seed=tc.seed)
    g = torch.Generator(device=core_env.device).manual_seed(0)
    actions = torch.rand(B, N, generator=g, device=core_env.device)

    def core_side():
        for _ in range(T):
            core_env.step(actions)

    rates = interleaved({"trainer": (trainer.update, B * T), "core": (core_side, B * T)}, repeats=repeats,
                        min_time=0.0, device=trainer.device)
    # where the trainer's time goes (best of the repeats, each part timed alone)
    roll, learn, orc = [], [], []
    for _ in range(max(2, repeats // 2)):
        (storage, _), t = timed(trainer.rollout, trainer.device)
        roll.append(t)
        learn.append(timed(lambda: trainer.learn(storage), trainer.device)[1])
        orc.append(timed(core_env.core.oracle_D_dB, trainer.device)[1])
    n_oracle = math.ceil(T / cfg.oracle_every)
    out = {
        "config": config, "algo": tc.algo, "N": N, "B": B, "rollout_steps": T,
        "sidelobe_kernel": env_cfg.sidelobe_kernel,
        "train": {k: getattr(cfg, k) for k in ("epochs", "minibatches", "bptt_chunk", "hidden", "oracle_every",
                                               "lr_schedule")},
        "trainer_steps_per_s": rates["trainer"]["steps_per_s"], "core_steps_per_s": rates["core"]["steps_per_s"],
        "trainer_median_steps_per_s": rates["trainer"]["median_steps_per_s"],
        "core_median_steps_per_s": rates["core"]["median_steps_per_s"], "repeats": repeats,
        "rollout_s": min(roll), "learn_s": min(learn), "oracle_s": n_oracle * min(orc),
        "core_s": B * T / rates["core"]["steps_per_s"],
    }
    out["ratio"] = out["trainer_steps_per_s"] / out["core_steps_per_s"]
    if profile_lstm:
        out["lstm_share_of_learn"] = _lstm_share(trainer)
    return out


# ---------------------------------------------------------------------- learning curves
def parse_setting(text: str) -> tuple[str, dict]:
    """``name:key=value,key=value`` -> (name, {key: value}) with YAML-typed values; ``name:`` = the config as is."""
    import yaml

    name, _, rest = text.partition(":")
    if not name:
        raise ValueError(f"--setting {text!r}: expected NAME:key=value,... (e.g. before:epochs=10,minibatches=1)")
    over = {}
    for item in filter(None, rest.split(",")):
        k, eq, v = item.partition("=")
        if not eq:
            raise ValueError(f"--setting {text!r}: {item!r} is not key=value")
        over[k.strip()] = yaml.safe_load(v)
    return name, over


def curve(config: str, overrides: dict, env_steps: int, sets=None, device=None) -> list[dict]:
    """Train ``config`` with ``overrides`` for ``env_steps``; one row per update (env steps, D, M, reward)."""
    tc = _load(config, {**overrides, "total_env_steps": int(env_steps), "max_wall_time_s": 1e9}, sets)
    _, cfg, trainer = _build(tc, device)
    rows, t0 = [], time.perf_counter()
    while trainer.global_step < cfg.total_env_steps:
        st = trainer.update()
        rows.append({"env_steps": trainer.global_step, "D_dB": st["D_dB"], "M_dB": st["M_dB"],
                     "reward_mean": st["reward_mean"], "approx_kl": st["loss/approx_kl"],
                     "learning_rate": st["learning_rate"], "wall_time_s": time.perf_counter() - t0})
    print(f"{config} {overrides}: {rows[-1]['env_steps']} env steps in {rows[-1]['wall_time_s']:.0f} s, "
          f"final D {rows[-1]['D_dB']:.2f} dB", file=sys.stderr, flush=True)
    return rows


def curves(config: str, settings: dict[str, dict], env_steps: int, sets=None, device=None,
           baselines: Optional[dict[str, str]] = None) -> dict:
    """Learning curves of every setting (same config and seed), in env steps. ``baselines`` maps a name
    to an earlier ``curves --json`` file (e.g. made by an older version of the code) whose one curve
    is shown first under that name."""
    out = {"config": config, "env_steps": env_steps, "seed": _load(config, sets=sets).seed, "settings": {},
           "machine": machine(device), "curves": {}}
    for name, path in (baselines or {}).items():
        prev = json.loads(Path(path).read_text())
        if len(prev.get("curves", {})) != 1 or Path(prev.get("config", "")).name != Path(config).name:
            raise ValueError(f"--baseline {name}={path}: expected a curves JSON of {Path(config).name} with one "
                             f"curve, got {Path(prev.get('config', '?')).name} with {len(prev.get('curves', {}))}")
        out["settings"][name] = {"from": f"{path} ({prev.get('command', '?')})"}
        out["curves"][name] = next(iter(prev["curves"].values()))
    out["settings"].update(settings)
    out["curves"].update({name: curve(config, over, env_steps, sets, device) for name, over in settings.items()})
    return out


def at_marks(rows: list[dict], marks: list[int], key: str = "D_dB", window: int = 5) -> list[float]:
    """Mean of ``key`` over the last ``window`` updates at or before each env-step mark."""
    out = []
    for m in marks:
        vals = [r[key] for r in rows if r["env_steps"] <= m][-window:]
        out.append(sum(vals) / len(vals) if vals else float("nan"))
    return out


def curves_markdown(data: dict, n_marks: int = 8, window: int = 5) -> str:
    """Table of D, M and reward at fixed env-step marks for every setting."""
    names = list(data["curves"])
    last = min(data["curves"][n][-1]["env_steps"] for n in names)
    marks = [round(last * (i + 1) / n_marks) for i in range(n_marks)]
    lines = ["| env steps | " + " | ".join(f"D {n} (dB) | M {n} (dB)" for n in names) + " |",
             "|---|" + "---|---|" * len(names)]
    cols = {n: (at_marks(data["curves"][n], marks, "D_dB", window), at_marks(data["curves"][n], marks, "M_dB", window))
            for n in names}
    for i, m in enumerate(marks):
        lines.append(f"| {m} | " + " | ".join(f"{cols[n][0][i]:.2f} | {cols[n][1][i]:.2f}" for n in names) + " |")
    walls = ", ".join(f"{n}: {data['curves'][n][-1]['wall_time_s']:.0f} s" for n in names)

    def late(rows, key):  # mean over the updates in the last quarter of the shortest run's env steps
        vals = [r[key] for r in rows if 0.75 * last < r["env_steps"] <= last]
        return sum(vals) / len(vals) if vals else float("nan")

    lates = "; ".join(f"{n}: D {late(data['curves'][n], 'D_dB'):.2f}, M {late(data['curves'][n], 'M_dB'):.2f}, "
                      f"reward {late(data['curves'][n], 'reward_mean'):.2f}" for n in names)
    lines += ["", f"Each value: mean over the last {window} updates up to the mark (policy sampled during the "
                  f"rollout). Over the last quarter ({round(0.75 * last):,}-{last:,} env steps), mean per update "
                  f"(dB): {lates}. Wall time of the whole run: {walls}."]
    return "\n".join(lines) + "\n"


def curves_png(data: dict, path: str | Path) -> None:
    """D and M against env steps for every setting."""
    from ..report.plots import offscreen_pyplot

    plt = offscreen_pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for name, rows in data["curves"].items():
        x = [r["env_steps"] for r in rows]
        axes[0].plot(x, [r["D_dB"] for r in rows], label=name, lw=1)
        axes[1].plot(x, [r["M_dB"] for r in rows], label=name, lw=1)
    from matplotlib.ticker import FuncFormatter

    for ax, lab in zip(axes, ("D (dB)", "M (dB)")):
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:.0f}k"))
        ax.set_xlabel("env steps")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"{Path(data['config']).name}, seed {data.get('seed', 0)}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.trainer", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed", help="trainer vs core env-steps/s (interleaved)")
    s.add_argument("--config", action="append", required=True, help="training YAML (repeatable)")
    s.add_argument("--repeats", type=int, default=5)
    c = sub.add_parser("curves", help="learning curves of several PPO settings, same seed")
    c.add_argument("--config", required=True)
    c.add_argument("--env-steps", type=int, default=128_000)
    c.add_argument("--setting", action="append", required=True, help="NAME:key=value,... (train overrides; env.KEY=value for an env field)")
    c.add_argument("--baseline", action="append", default=None,
                   help="NAME=FILE: also show the one curve of an earlier `curves --json` FILE (e.g. made by an "
                        "older version of the code, same config and seed) first, as NAME (repeatable)")
    c.add_argument("--png", default=None)
    for q in (s, c):
        q.add_argument("--set", action="append", default=None, help="dotted override of the config, e.g. train.num_envs=16")
        q.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
        q.add_argument("--device", default=None)
        q.add_argument("--json", default=None, help="write the result as JSON to this file")
    a = p.parse_args(argv)
    set_threads(a.threads)
    try:
        if a.cmd == "speed":
            out = {"machine": machine(a.device),
                   "rows": [speed(cfg, repeats=a.repeats, device=a.device, sets=a.set) for cfg in a.config]}
            out["machine_after"] = machine(a.device)
            for r in out["rows"]:
                print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()}), flush=True)
        else:
            base = {}
            for item in a.baseline or []:
                name, eq, path = item.partition("=")
                if not (name and eq and path):
                    raise ValueError(f"--baseline {item!r}: expected NAME=FILE")
                base[name] = path
            out = curves(a.config, dict(parse_setting(t) for t in a.setting), a.env_steps, a.set, a.device, base)
            out["command"] = "python -m marl_vaa.bench.trainer " + " ".join(sys.argv[1:] if argv is None else argv)
            print(curves_markdown(out))
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"python -m marl_vaa.bench.trainer: {e}") from None
    if a.json:
        from ..runio import atomic_write_text

        atomic_write_text(a.json, json.dumps(out, indent=1))
    if a.cmd == "curves" and a.png:
        curves_png(out, a.png)


if __name__ == "__main__":
    main()
