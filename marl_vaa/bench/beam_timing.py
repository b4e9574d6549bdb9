"""Env-steps/s of the batched core by beam timing and sharing, interleaved in one process.

``python -m marl_vaa.bench.beam_timing`` builds one ``SwarmVectorEnv`` per variant (paper-N geometry,
moderate Dryden, position hold, 4096-direction training sampler, oracle off as in training), then
``--repeats`` times steps each variant in turn for at least ``--seconds`` (``timing.interleaved``, the order
reversed every other round) and keeps each variant's best rate, so
that load on a shared machine hits every variant alike. Prints env-steps/s and the ratio to decision timing.
"""

from __future__ import annotations

import argparse
import json

import torch

from .timing import interleaved

SCENARIO = dict(wind="dryden", wind_params={"intensity": "moderate"}, motion="hold", info_oracle=False)
VARIANTS = {
    "decision": {},
    "interval, M at every sub-step": dict(beam_timing="interval", beam_substeps=5),
    "interval, M at t and t + dt": dict(beam_timing="interval", beam_substeps=5, sidelobe_substeps=1),
    "interval, M at t and t + dt, phasor": dict(beam_timing="interval", beam_substeps=5, sidelobe_substeps=1,
                                                shared="phasor"),
    "decision, phasor over 5 rounds": dict(shared="phasor", consensus_rounds=5, comm_range=30.0),
}


def bench(n_uavs: int = 16, n_envs: int = 64, repeats: int = 5, seconds: float = 1.0) -> dict:
    """{variant: best env-steps/s} over ``repeats`` interleaved rounds of ``seconds`` each."""
    from ..envs import SwarmVectorEnv

    envs = {}
    for name, extra in VARIANTS.items():
        env = SwarmVectorEnv(num_envs=n_envs, seed=0, preset=f"paper-{n_uavs}", **SCENARIO, **extra)
        env.reset(seed=0)
        envs[name] = env
    actions = torch.rand(n_envs, n_uavs, generator=torch.Generator().manual_seed(0))
    sides = {name: ((lambda env=env: env.step(actions)), n_envs) for name, env in envs.items()}
    return {name: r["steps_per_s"] for name, r in interleaved(sides, repeats=repeats, min_time=seconds).items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavs", type=int, default=16, help="UAVs per swarm N (default: 16)")
    ap.add_argument("--envs", type=int, default=64, help="swarms stepped at once B (default: 64)")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds; the best is kept (default: 5)")
    ap.add_argument("--seconds", type=float, default=1.0, help="minimum time per variant per round, s (default: 1.0)")
    ap.add_argument("--json", default=None, help="also write the rates to this JSON file")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    rates = bench(args.uavs, args.envs, args.repeats, args.seconds)
    print(f"N = {args.uavs}, B = {args.envs}, best of {args.repeats} interleaved rounds of {args.seconds} s, "
          f"1 torch thread")
    for name, r in rates.items():
        print(f"{name:>38}: {r:8.0f} env-steps/s ({r / rates['decision']:.0%} of decision)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rates, f, indent=1)


if __name__ == "__main__":
    main()
