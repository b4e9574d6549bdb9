"""``marl-vaa quickstart``: the main job on the default scenario, in a few minutes on 2 cores.

Trains MAPPO (decentralised, shared LSTM actor + centralised critic) and PPO-LA (the paper's
centralised LSTM PPO) briefly on paper-8 with moderate Dryden turbulence and position hold, then
evaluates them beside ``static``, ``phase_rule`` and ``oracle`` on the same held-out episodes,
prints a table and writes ``out/quickstart/quickstart.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from .evaluate import evaluate_policy, resolve_policy, write_results
from .report.quickstart import quickstart_figure, summary_table
from .runio import read_progress
from .train import load_train_config, read_config_dir, train


def run(minutes: float = 2.0, episodes: int = 10, out: str = "out/quickstart", seed: int = 0,
        refined_episodes: int = 2) -> dict:
    """Train both recurrent wirings for ``minutes`` each, evaluate, print, plot. Returns the summaries."""
    out_dir = Path(out)
    configs = read_config_dir()
    summaries = {}
    env_cfg = None
    for algo in ("mappo", "ppo_la"):
        tc = load_train_config(configs / f"{algo}-paper-8.yaml",
                               sets=[f"train.max_wall_time_s={minutes * 60}", f"run_dir={out_dir / 'runs' / algo}",
                                     f"seed={seed}"])
        env_cfg = tc.env_config()
        print(f"training {algo} for up to {minutes:g} min ({tc.run_dir}) ...", flush=True)
        train(tc, progress=True)
    for name in ("static", "phase_rule", "oracle", "mappo", "ppo_la"):
        spec = name if name in ("static", "phase_rule", "oracle") else str(out_dir / "runs" / name)
        res = evaluate_policy(resolve_policy(spec), env_cfg, episodes=episodes, refined_episodes=refined_episodes)
        write_results(res, out_dir / "eval" / name)
        summaries[name] = res["summary"]
    print(f"\nevaluation: paper-8, moderate Dryden, hold, {episodes} held-out episodes (95% CI over episodes); "
          f"M on {summaries['static']['sampler']}, M refined on {refined_episodes} episodes at the last step")
    print(summary_table(summaries))
    _plot(summaries, out_dir)
    print(f"wrote {out_dir / 'quickstart.png'}")
    return summaries


def _plot(summaries: dict, out_dir: Path) -> None:
    curves = {algo: [read_progress(out_dir / "runs" / algo)] for algo in ("mappo", "ppo_la")}
    quickstart_figure(summaries, curves, out_dir / "quickstart.png",
                      "marl-vaa quickstart: paper-8, moderate Dryden turbulence, position hold")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa quickstart", description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=2.0, help="training wall time per algorithm")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--out", default="out/quickstart")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    torch.set_num_threads(2)
    run(a.minutes, a.episodes, a.out, a.seed)


if __name__ == "__main__":
    main()
