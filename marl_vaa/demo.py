"""The quick-start demo: a swarm in the wind with three non-learning weightings.

Deploys the preset swarm, lets the configured wind act for one episode (100 s for the paper
presets) and prints D and M over time for the calibrated (static) weights, the local phase rule
w_i = max(0, cos delta_i) and the amplitude oracle, then writes beam-pattern PNGs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from .config import load_env_config
from .core import SwarmCore
from .physics import phase_rule_weights
from .physics.pattern import beam_window
from .report.demo import beam_panels_figure
from .yaml_input import parse_sets


def run_demo(preset: str = "paper-8", out_dir: str = "out/demo", seed: int = 0, every: int = 20, **overrides) -> dict:
    """Run the demo; returns {policy: {"t": [...], "D_dB": [...], "M_dB": [...]}} and writes PNGs."""
    cfg = load_env_config(preset, **overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    cores = {}
    for name in ("static", "phase_rule", "oracle"):
        core = SwarmCore(cfg, n_envs=1, seed=seed)
        core.reset(seed=seed)  # same swarm and same wind for every weighting
        rows = {"t": [], "D_dB": [], "M_dB": []}
        for step in range(cfg.max_cycles):
            if name == "static":
                w = core.init_weights
            elif name == "phase_rule":
                delta = core.phase_offsets(core.estimates)
                w = phase_rule_weights(delta)
            else:
                w = core.oracle_weights()
            core.step(w)
            m = core.metrics
            rows["t"].append(float(core.t[0]) - cfg.dt)
            rows["D_dB"].append(float(m.D_dB[0]))
            rows["M_dB"].append(float(m.M_dB[0]))
        results[name] = rows
        cores[name] = core
    sampler = cores["static"].sampler.describe()
    print(f"preset {preset}: N={cfg.n_uavs}, wind={cfg.wind} {cfg.wind_speed} m/s, motion={cfg.motion}, "
          f"seed={seed}; D exact (sphere), M on {sampler}")
    header = f"{'t (s)':>6} | " + " | ".join(f"{n:>10} D / M (dB)" for n in results)
    print(header)
    print("-" * len(header))
    for i in range(0, cfg.max_cycles, every):
        cells = " | ".join(f"{results[n]['D_dB'][i]:8.2f} / {results[n]['M_dB'][i]:6.2f}  " for n in results)
        print(f"{results['static']['t'][i]:6.1f} | {cells}")
    print("mean over the episode: " + ", ".join(
        f"{n}: D {np.mean(r['D_dB']):.2f} dB, M {np.mean(r['M_dB']):.2f} dB" for n, r in results.items()))
    _plot(cfg, seed, cores, out)
    print(f"wrote {out / 'beam_before_after.png'}")
    return results


def _plot(cfg, seed, cores, out: Path) -> None:
    start = SwarmCore(cfg, n_envs=1, seed=seed)
    start.reset(seed=seed)
    panels = [("before the wind", start), ("after, static weights", cores["static"]),
              ("after, phase rule", cores["phase_rule"]), ("after, oracle", cores["oracle"])]
    beam_panels_figure([(title, *beam_window(core), float(core.metrics.D_dB[0]), float(core.t[0]))
                        for title, core in panels], out / "beam_before_after.png",
                       f"Beam around the base station (cyan +), {cfg.n_uavs} UAVs, {cfg.wind} wind at "
                       f"{cfg.wind_speed:g} m/s, seed {seed}")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa demo", description=__doc__)
    p.add_argument("--preset", default="paper-8")
    p.add_argument("--out", default="out/demo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (YAML value)")
    a = p.parse_args(argv)
    overrides = parse_overrides(a.set)
    try:
        load_env_config(a.preset, **overrides)  # bad input: one line, no traceback
    except ValueError as e:
        raise SystemExit(f"marl-vaa demo: {e}") from None
    run_demo(a.preset, a.out, a.seed, **overrides)


def parse_overrides(items) -> dict:
    """['wind=dryden', 'wind_params.intensity=moderate'] -> {'wind': 'dryden', 'wind_params': {...}} (YAML values);
    SystemExit with one line for a malformed item."""
    try:
        return parse_sets(items)
    except ValueError as e:
        raise SystemExit(str(e)) from None


if __name__ == "__main__":
    main()
