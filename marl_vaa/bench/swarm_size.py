"""Cost of one simulator step against the swarm size N: the basis of ``config.MAX_UAVS``.

For each N, a fresh process builds a ``SwarmVectorEnv`` with one swarm (paper-8 airspace scaled so
the UAVs fit, moderate Dryden turbulence, position hold), resets it and times ``step`` with the
amplitude oracle on (evaluation) and off (training); it reports seconds per step and the process's
peak resident memory (sizes above the cap are measured by lifting it in that process only). Run: ``python -m marl_vaa.bench.swarm_size [--sizes 64 256 1024 2048]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time, torch
torch.set_num_threads(1)
import marl_vaa.config
from marl_vaa.envs import SwarmVectorEnv
n, oracle, steps = int(sys.argv[1]), sys.argv[2] == "1", int(sys.argv[3])
marl_vaa.config.MAX_UAVS = max(n, marl_vaa.config.MAX_UAVS)  # measure past the cap too
env = SwarmVectorEnv(num_envs=1, seed=0, preset="paper-8", n_uavs=n, d_min=0.0, wind="dryden",
                     wind_params={"intensity": "moderate"}, motion="hold", info_oracle=oracle)
env.reset(seed=0)
w = torch.ones(1, n)
env.step(w)
t0 = time.perf_counter()
for _ in range(steps):
    env.step(w)
dt = (time.perf_counter() - t0) / steps
print(json.dumps({"n_uavs": n, "info_oracle": oracle, "s_per_step": dt,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def measure(n: int, oracle: bool, steps: int) -> dict:
    """Seconds per step and peak RSS (MB) of one swarm of ``n`` UAVs, measured in a fresh process."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), "1" if oracle else "0", str(steps)],
                         capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.swarm_size", description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[64, 256, 1024, 2048], help="swarm sizes N")
    p.add_argument("--steps", type=int, default=3, help="timed steps per size (after one warm-up step)")
    a = p.parse_args(argv)
    print(f"{'N':>6} {'oracle':>6} {'s/step':>9} {'peak RSS MB':>12}")
    for n in a.sizes:
        for oracle in (False, True):
            r = measure(n, oracle, a.steps)
            print(f"{n:>6} {str(oracle):>6} {r['s_per_step']:>9.4f} {r['peak_rss_mb']:>12.0f}", flush=True)


if __name__ == "__main__":
    main()
