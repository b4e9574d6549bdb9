"""How many hold sub-steps the interval beam score needs: K-point means against a 20-point mean.

``python -m marl_vaa.bench.hold_points`` flies each realistic preset with ``beam_substeps: 20`` and, every step,
scores the held weights of the phase rule and of the decision-instant oracle on the 20 sub-step points of the
hold and on every K-point subset t + k dt / K (k = 1..K, K dividing 20) of the same trajectory, so the
difference is the quadrature error alone. It prints, per preset, policy and K, the mean and the 95th
percentile over steps and swarms of |10 log10 mean_K - 10 log10 mean_20| for D and for M.
"""

from __future__ import annotations

import argparse
import json

import torch

from ..config import load_env_config
from ..core import SwarmCore
from ..physics.beam import hold_mean

KS = (1, 2, 4, 5, 10, 20)


def hold_point_errors(preset: str, n_envs: int = 16, steps: int = 100, seed: int = 0, fine: int = 20) -> dict:
    """{policy: {K: {"D_bias", "D_mean", "D_p95", "M_..."}}}: K-point minus fine-point hold means (dB): mean
    signed error, mean and 95th percentile of its magnitude over steps and swarms."""
    cfg = load_env_config(preset, beam_substeps=fine, sidelobe_substeps=None, info_oracle=False, max_cycles=steps + 1)
    core = SwarmCore(cfg, n_envs=n_envs, seed=seed)
    core.reset(seed=seed)
    errs = {p: {k: {"D": [], "M": []} for k in KS if fine % k == 0} for p in ("phase_rule", "oracle")}
    for _ in range(steps):
        path = torch.cat([core.positions.unsqueeze(1), core.peek_hold_positions()], 1)  # [B, fine + 1, N, 3]
        weights = {"phase_rule": torch.cos(core.phase_error_estimates()).clamp_min(0.0),
                   "oracle": core.oracle_weights()}
        for name, w in weights.items():
            d = core.meter.hold_directivity(path, core.phases, w)[0]  # [B, fine + 1]
            m = core.meter.hold_sidelobes(path, core.phases, w, core.mainlobe)
            ref_d, ref_m = 10 * torch.log10(hold_mean(d)), 10 * torch.log10(hold_mean(m))
            for k in errs[name]:
                idx = [fine // k * j for j in range(k + 1)]
                errs[name][k]["D"].append(10 * torch.log10(hold_mean(d[:, idx])) - ref_d)
                errs[name][k]["M"].append(10 * torch.log10(hold_mean(m[:, idx])) - ref_m)
        core.step(weights["phase_rule"])
    out = {}
    for name, per_k in errs.items():
        out[name] = {}
        for k, e in per_k.items():
            row = {}
            for q in ("D", "M"):
                x = torch.cat(e[q]).double()
                row[f"{q}_bias"] = float(x.mean())
                row[f"{q}_mean"] = float(x.abs().mean())
                row[f"{q}_p95"] = float(torch.quantile(x.abs(), 0.95))
            out[name][k] = row
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["realistic-8", "realistic-16"],
                    help="presets to measure (default: realistic-8 realistic-16)")
    ap.add_argument("--envs", type=int, default=16, help="swarms per preset (default: 16)")
    ap.add_argument("--steps", type=int, default=100, help="steps per swarm (default: 100)")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    ap.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    result = {}
    print(f"|K-point mean - 20-point mean| of the hold-interval beam score, dB ({args.envs} swarms x "
          f"{args.steps} steps, seed {args.seed}; the phase rule flies)")
    print(f"{'preset':>13} {'policy':>10} {'K':>3} {'D bias':>7} {'D |e|':>7} {'D p95':>7} {'M bias':>7} "
          f"{'M |e|':>7} {'M p95':>7}")
    for preset in args.presets:
        result[preset] = r = hold_point_errors(preset, args.envs, args.steps, args.seed)
        for name, per_k in r.items():
            for k, row in per_k.items():
                print(f"{preset:>13} {name:>10} {k:>3} {row['D_bias']:7.3f} {row['D_mean']:7.3f} {row['D_p95']:7.3f} "
                      f"{row['M_bias']:7.3f} {row['M_mean']:7.3f} {row['M_p95']:7.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
