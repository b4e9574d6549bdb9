"""What the local velocity estimate is worth on a realistic preset: the phase rule with the phase error
predicted over the hold by the UAV's velocity relative to a centre velocity.

    python train/velocity_prediction.py [--preset realistic-8] [--episodes 16] [--seed 1000003]

Every UAV weights itself w_i = max(0, cos(delta_hat_i + k u . (v_i - v_c) h)) with k = 2 pi / lambda,
u the direction to the base station and h the prediction horizon (s; h = 0 is ``phase_rule``), where
v_i is the UAV's velocity estimate (or, as a reference, its true velocity) and v_c the swarm's mean
velocity, true or estimated alike. D is the step's score (the hold-interval mean under
``beam_timing: interval``), averaged over the episodes' 200 steps on the held-out episodes of the
evaluation (seed 1000003). It also prints the rms error of delta_hat_i at the decision instant and
the rms phase change over 0.3 s of the hold that the own velocity predicts, with and without the
swarm's common motion: the common part moves the phase centre too and cancels in delta.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.config import load_env_config  # noqa: E402
from marl_vaa.envs.vector import SwarmVectorEnv  # noqa: E402

HORIZONS = (0.0, 0.05, 0.1, 0.25)  #: prediction horizons h (s)


def mean_D(cfg, h: float, true_velocity: bool, episodes: int, seed: int) -> float:
    """Mean D (dB) of the predicted phase rule over ``episodes`` held-out episodes."""
    env = SwarmVectorEnv(cfg, num_envs=episodes, seed=seed)
    env.reset(seed=seed)
    core, k = env.core, 2 * math.pi / cfg.wavelength
    total = 0.0
    for _ in range(cfg.max_cycles):
        _, u = core.bs_direction(core.position_estimates())
        v = core.velocities if true_velocity else core.velocity_estimates()
        ahead = k * h * torch.einsum("bnc,bc->bn", v - v.mean(1, keepdim=True), u)
        *_, info = env.step(torch.clamp(torch.cos(core.phase_error_estimates() + ahead), min=0.0))
        total += float(info["D_dB"].mean())
    return total / cfg.max_cycles


def phase_change_rms(cfg, episodes: int, seed: int, horizon: float = 0.3) -> tuple[float, float, float]:
    """rms (rad) of the estimate error delta_hat - delta at the decision instant, and of the phase change
    over ``horizon`` s predicted by the true own velocity and by the velocity relative to the swarm's
    mean, under the phase rule's weights."""
    env = SwarmVectorEnv(cfg, num_envs=episodes, seed=seed)
    env.reset(seed=seed)
    core, k = env.core, 2 * math.pi / cfg.wavelength
    own, rel, err = [], [], []
    for _ in range(cfg.max_cycles // 2):
        e = core.phase_error_estimates() - core.phase_offsets(core.positions)
        err.append(torch.atan2(torch.sin(e), torch.cos(e)).flatten())
        _, u = core.bs_direction(core.positions)
        v = core.velocities
        own.append(k * horizon * torch.einsum("bnc,bc->bn", v, u).flatten())
        rel.append(k * horizon * torch.einsum("bnc,bc->bn", v - v.mean(1, keepdim=True), u).flatten())
        env.step(torch.clamp(torch.cos(core.phase_error_estimates()), min=0.0))
    rms = lambda xs: float(torch.cat(xs).pow(2).mean().sqrt())
    return rms(err), rms(own), rms(rel)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="realistic-8", help="environment preset (default: realistic-8)")
    ap.add_argument("--episodes", type=int, default=16, help="held-out episodes (default: 16)")
    ap.add_argument("--seed", type=int, default=1000003, help="seed of the held-out episodes (default: 1000003)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    cfg = load_env_config(args.preset, reward="db")
    err, own, rel = phase_change_rms(cfg, args.episodes, args.seed)
    print(f"{args.preset}: rms error of delta_hat at the decision instant {err:.2f} rad; rms phase change over 0.3 s from the own velocity {own:.2f} rad, "
          f"from the velocity relative to the swarm's mean {rel:.2f} rad")
    print("| h (s) | D, true velocities (dB) | D, velocity estimates (dB) |")
    print("|---|---|---|")
    for h in HORIZONS:
        print(f"| {h:g} | {mean_D(cfg, h, True, args.episodes, args.seed):.2f} | "
              f"{mean_D(cfg, h, False, args.episodes, args.seed):.2f} |")


if __name__ == "__main__":
    main()
