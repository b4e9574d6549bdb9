"""What a learned policy sees and does under each motion model, against what it saw in training.

    python train/observation_ranges.py RUN_DIR [RUN_DIR ...] [--wind dryden] [--speed 6] [--motions hold,drift]
                                       [--episodes 8] [--seed 1000003]

For every run, plays ``--episodes`` episodes of the run's training env in the given wind (Dryden at moderate
intensity by default) under each motion model, and also in the run's own training env, with the
policy's deterministic action. Prints, per setting, the mean D (dB), the mean weight and the share of
weights exactly 0 (a UAV switched off; all of them: D at the core's -30 dB floor) over the episode,
and the 99th percentile of |value| of every observation column (displacements in metres, the rest as
docs/environments.md defines them). A column whose evaluation range is far outside its training range
is an input the policy never learned to read. Seeded: same arguments, same numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.envs.vector import SwarmVectorEnv  # noqa: E402
from marl_vaa.evaluate import resolve_policy  # noqa: E402
from marl_vaa.train import load_train_config  # noqa: E402


def play(policy, cfg, episodes: int, seed: int) -> dict:
    """Mean D (dB), mean weight, share of weights exactly 0 and per-column 99th percentile of |observation|."""
    cfg = cfg.for_evaluation(info_oracle=False)
    venv = SwarmVectorEnv(cfg, num_envs=episodes, seed=seed)
    obs, state, _ = venv.reset(seed=seed)
    policy.reset(episodes, device=venv.core.device)
    starts = torch.ones(episodes, device=venv.core.device)
    rows, d, w_mean, w_zero = [], [], [], []
    for _ in range(cfg.max_cycles):
        rows.append(obs.reshape(-1, obs.shape[-1]).abs().float().cpu())
        w = policy.act(obs, state, venv.core, starts)
        w_mean.append(float(w.mean()))
        w_zero.append(float((w <= 0).float().mean()))
        obs, state, _, term, trunc, info = venv.step(w.to(venv.core.dtype))
        d.append(float(info["D_dB"].mean()))
        starts = (term | trunc).float()
    q = np.percentile(torch.cat(rows).double().numpy(), 99, axis=0)  # numpy: no input-size limit
    return {"D_dB": sum(d) / len(d), "w": sum(w_mean) / len(w_mean), "w0": sum(w_zero) / len(w_zero),
            "p99": dict(zip(venv.core.feature_names(), q.tolist()))}


def _positive(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return n


def main(argv=None) -> None:
    first, rest = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="python train/observation_ranges.py", description=first, epilog=rest,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run directories (with policy.pt and config.yaml)")
    p.add_argument("--wind", default="dryden", help="evaluation wind type (default: dryden, moderate intensity)")
    p.add_argument("--speed", type=float, default=6.0, help="evaluation mean wind speed, m/s (default: 6)")
    p.add_argument("--motions", default="hold,drift", help="comma-separated motion models (default: hold,drift)")
    p.add_argument("--episodes", type=_positive, default=8, help="episodes per setting, >= 1 (default: 8)")
    p.add_argument("--seed", type=int, default=1000003, help="episode seed (default: the held-out seed 1000003)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    wind_params = {"intensity": "moderate"} if a.wind == "dryden" else {}
    for run in a.runs:
        try:
            policy = resolve_policy(run)
            tc = load_train_config(run / "config.yaml", [])
        except (ValueError, FileNotFoundError) as e:
            raise SystemExit(f"observation_ranges: {e}") from None
        train_env = tc.env_config()
        preset = tc.env.get("preset", "paper-8")
        settings = [(f"training env ({train_env.wind}, {train_env.motion})", train_env)]
        try:
            settings += [(f"{a.wind} {a.speed:g} m/s, {m}",  # the training env (what the policy reads) in another wind and motion
                          train_env.replace(wind=a.wind, wind_speed=a.speed, motion=m, wind_params=wind_params))
                         for m in a.motions.split(",")]
        except ValueError as e:
            raise SystemExit(f"observation_ranges: {e}") from None
        print(f"## {run.name} ({preset}, {a.episodes} episodes, seed {a.seed})")
        try:
            results = [(label, play(policy, cfg, a.episodes, a.seed)) for label, cfg in settings]
        except ValueError as e:  # an unknown wind or motion, a bad speed: one line
            raise SystemExit(f"observation_ranges: {e}") from None
        cols = list(results[0][1]["p99"])
        print("| setting | D (dB) | mean weight | weights at 0 | " + " | ".join(f"{c} p99" for c in cols) + " |")
        print("|---|---|---|---|" + "---|" * len(cols))
        for label, r in results:
            print(f"| {label} | {r['D_dB']:.2f} | {r['w']:.2f} | {r['w0']:.2f} | " + " | ".join(f"{r['p99'][c]:.3g}" for c in cols) + " |")
        print()


if __name__ == "__main__":
    main()
