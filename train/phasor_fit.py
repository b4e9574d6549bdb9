"""How well each UAV's phasor over the coming hold can be predicted from what it observes: the fit (R^2) of
the raw estimate and of the Kalman filter's expected phasor to the true one.

    python train/phasor_fit.py [--config configs/mappo-realistic-16.yaml] [--envs 32] [--steps 400] [--seed 5]

The target is what ``train.aux_phasor`` regresses: z_i = sum_k a_k exp(j delta_ik), UAV i's true phasor
over the points where the step scores the beam (``SwarmCore.hold_phasor``; max(0, Re z_i) is
clairvoyant_local's weight). Predictors, each (Re, Im) per UAV at the decision instant:
``raw``: exp(j delta_hat_i) of its current position estimate (the phase rule's input, max(0, cos delta_hat_i));
``raw, best scale``: the same times the one scalar that fits best (the hold and the noise shrink the phasor);
``kalman``: the expected phasor over the hold from the constant-velocity Kalman filters of its own estimates
(``env.observe_filter``'s columns, kalman_rule's input, max(0, Re)). R^2 = 1 - (summed squared error) /
(summed variance of the targets' two components), the definition of ``aux_r2`` in progress.csv. The
training config's environment (``shared: centroid``), weights all 1 (they do not move the UAVs), steps
after each env's first 20 (the filters' start-up) only. Seeded: same arguments, same numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from marl_vaa.core import SwarmCore  # noqa: E402
from marl_vaa.train import load_train_config  # noqa: E402

WARMUP = 20  #: steps of each episode left out (the filters start from one estimate)


def fits(config: str, envs: int, steps: int, seed: int) -> dict:
    """{predictor: R^2} and the target's variance, over ``envs`` swarms x ``steps`` steps of ``config``'s env."""
    cfg = load_train_config(config).env_config().replace(observe_filter=True, shared="centroid")
    core = SwarmCore(cfg, envs, seed=seed)
    core.reset()
    core.record_hold_phasor = True
    preds = {"raw": [], "kalman": []}
    targets = []
    for _ in range(steps):
        keep = core.steps >= WARMUP
        d = core.phase_error_estimates()
        raw = torch.stack([torch.cos(d), torch.sin(d)], -1)
        kf = core.filter_features()
        core.step(torch.ones(envs, core.N))
        if bool((core.steps >= cfg.max_cycles).any()):
            core.reset(core.steps >= cfg.max_cycles)
        targets.append(core.hold_phasor[keep].double())
        preds["raw"].append(raw[keep].double())
        preds["kalman"].append(kf[keep].double())
    y = torch.cat(targets).reshape(-1, 2)
    sst = float(((y - y.mean(0)) ** 2).sum())
    out = {"rows": y.shape[0], "target_var": sst / y.shape[0]}
    for name, p in preds.items():
        x = torch.cat(p).reshape(-1, 2)
        out[name] = 1.0 - float(((x - y) ** 2).sum()) / sst
        if name == "raw":
            c = float((x * y).sum() / (x * x).sum())  # the least-squares scale
            out["raw, best scale"] = 1.0 - float(((c * x - y) ** 2).sum()) / sst
            out["raw scale"] = c
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python train/phasor_fit.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/mappo-realistic-16.yaml", help="training config whose env is used")
    p.add_argument("--envs", type=int, default=32, help="swarms stepped at once")
    p.add_argument("--steps", type=int, default=400, help="steps of every swarm (episodes restart at max_cycles)")
    p.add_argument("--seed", type=int, default=5)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    r = fits(a.config, a.envs, a.steps, a.seed)
    print(f"{a.config}: {r['rows']} UAV-steps, target variance {r['target_var']:.3f} (Re + Im)")
    print(f"R^2 raw estimate {r['raw']:.3f}; raw, best scale ({r['raw scale']:.3f}) {r['raw, best scale']:.3f}; "
          f"kalman {r['kalman']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
