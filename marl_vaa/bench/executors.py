"""Benchmark: the same tiny comparison with ``--executor local`` and ``--executor ray`` on this machine,
and Ray's per-task overhead (``python -m marl_vaa.bench.executors``; needs ``pip install marl-vaa[ray]``).

Prints a markdown table: wall seconds of each executor (a fresh output folder each), the seconds to
start a local Ray, and the mean round trip of an empty task (``num_cpus=1``) once the workers are warm.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import torch
import yaml

TINY = {
    "name": "tiny",
    "algos": ["mappo"],
    "fixed_policies": ["static", "phase_rule"],
    "presets": ["paper-8"],
    "seeds": [0, 1],
    "torch_threads": 1,
    "train_env": {"motion": "hold", "reward": "db", "max_cycles": 8,
                  "sampler_params": {"n_points": 256, "antipodal": True}, "wind": "dryden"},
    "train_budget": {"mappo": {"num_envs": 2, "rollout_steps": 8, "bptt_chunk": 4, "epochs": 1,
                               "total_env_steps": 32, "oracle_every": 4}},
    "eval": {"episodes": 2, "winds": ["dryden"], "speeds": [5.0], "refined_episodes": 0},
    "generalisation": {"noise": {"position_noise": [0.0, 0.02]}},
    "paper_values": {"swarms": 0},
}  #: 2 training runs, 2 oracle references, 7 evaluation cells


def _noop() -> int:
    return 0


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.executors", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", type=int, default=200, help="empty tasks timed for the per-task overhead (default: 200)")
    p.add_argument("--cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    a = p.parse_args(argv)
    import ray

    from ..compare import main as compare

    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        cfg = Path(d) / "tiny.yaml"
        cfg.write_text(yaml.safe_dump(TINY))
        t0 = time.perf_counter()
        compare(["--config", str(cfg), "--out", str(Path(d) / "local"), "--no-progress"])
        rows.append(("compare, --executor local", time.perf_counter() - t0))
        t0 = time.perf_counter()
        ray.init(address="local", num_cpus=a.cpus, include_dashboard=False, log_to_driver=False)
        rows.append(("start a local Ray (ray.init)", time.perf_counter() - t0))
        t0 = time.perf_counter()
        compare(["--config", str(cfg), "--out", str(Path(d) / "ray"), "--no-progress", "--executor", "ray"])
        rows.append(("compare, --executor ray (Ray already started)", time.perf_counter() - t0))
    noop = ray.remote(num_cpus=1)(_noop)
    ray.get([noop.remote() for _ in range(10)])  # warm workers
    t0 = time.perf_counter()
    for _ in range(a.tasks):
        ray.get(noop.remote())
    serial = (time.perf_counter() - t0) / a.tasks
    t0 = time.perf_counter()
    ray.get([noop.remote() for _ in range(a.tasks)])
    batched = (time.perf_counter() - t0) / a.tasks
    cpus = int(ray.cluster_resources().get("CPU", 0))
    ray.shutdown()
    print(f"{platform.machine()}, {os.cpu_count()} CPU cores, torch {torch.__version__}, ray {ray.__version__}, "
          f"local Ray with {cpus} CPUs; tiny comparison: {len(TINY['seeds'])} training runs, 2 oracle "
          "references, 7 cells, torch_threads 1.\n")
    print("| what | seconds |\n|---|---|")
    for name, s in rows:
        print(f"| {name} | {s:.1f} |")
    print(f"| one empty task, submitted and awaited one at a time | {serial * 1e3:.2f} ms |")
    print(f"| one empty task, {a.tasks} submitted at once | {batched * 1e3:.2f} ms |")


if __name__ == "__main__":
    main()
