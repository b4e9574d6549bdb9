"""The acceleration noise q of kalman_rule's constant-velocity model, measured from the true motion.

    python train/kalman_accel_psd.py [--preset realistic-8] [--envs 32] [--steps 60]

For each scenario of the fixed-policy table (moderate Dryden with position hold; linear shear with
drift) it flies ``--envs`` swarms for ``--steps`` decisions without estimation noise and measures the
error of the constant-velocity prediction r(t) + v(t) h against the true position at the hold's
points h = 0.1, 0.3 and 0.5 s. A white-acceleration model with spectral density q predicts a per-axis
error variance of q h^3 / 3, so q_eff = 3 var / h^3 is the q that matches the motion at that horizon
(marl_vaa.estimation.DEFAULT_ACCEL_PSD holds the values used). The first 10 decisions are skipped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.config import load_env_config  # noqa: E402
from marl_vaa.core import SwarmCore  # noqa: E402

SCENARIOS = {"hold, moderate Dryden": dict(wind="dryden", wind_params={"intensity": "moderate"}, motion="hold"),
             "drift, linear shear": dict(wind="shear", wind_params={"profile": "linear"}, motion="drift")}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python train/kalman_accel_psd.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="realistic-8")
    p.add_argument("--envs", type=int, default=32)
    p.add_argument("--steps", type=int, default=60)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    for label, sc in SCENARIOS.items():
        cfg = load_env_config(a.preset, **sc, info_oracle=False, position_noise=0.0, position_bias_sigma=0.0,
                              velocity_noise=0.0)
        core = SwarmCore(cfg, a.envs, seed=0)
        core.reset()
        offsets = core.hold_offsets().tolist()[1:]  # the sub-steps t + k dt / K, k = 1..K (peek_hold_positions)
        errs = {h: [] for h in offsets}
        for t in range(a.steps):
            p0, v0 = core.positions.clone(), core.velocities.clone()
            path = core.peek_hold_positions()
            if t >= 10:
                for j, h in enumerate(offsets):
                    errs[h].append(path[:, j] - (p0 + v0 * h))
            core.step(torch.ones(a.envs, core.N))
        for h in offsets:
            if round(h * 10) % 2 == 0:  # h = 0 (the decision instant), 0.2 and 0.4 s: skipped
                continue
            var = float(torch.cat(errs[h]).pow(2).mean())
            print(f"{a.preset}, {label}: h = {h:.1f} s, rms error {var ** 0.5 * 1e3:.3f} mm per axis, "
                  f"q_eff = {3 * var / h ** 3:.3g} m^2/s^3")


if __name__ == "__main__":
    main()
