"""The quick-start demo: a swarm in the wind with three non-learning weightings.

Deploys the preset swarm, lets the configured wind act for one episode (100 s for the paper
presets) and prints D and M over time for the calibrated (static) weights, the local phase rule
w_i = max(0, cos delta_i) and the amplitude oracle, then writes two PNGs from the same numbers.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from .artifacts import check_folder
from .config import load_env_config, preset_names
from .core import SwarmCore
from .physics import phase_rule_weights
from .physics.pattern import beam_window
from .report.demo import beam_panels_figure
from .report.plots import offscreen_pyplot
from .yaml_input import parse_sets

POLICIES = ("static", "phase_rule", "oracle")


def _weights(name: str, core, cfg):
    """The weighting ``name`` at the core's current state (calibrated, local phase rule, amplitude oracle)."""
    if name == "static":
        return core.init_weights
    if name == "phase_rule":
        return phase_rule_weights(core.phase_offsets(core.estimates))
    return core.oracle_weights()


def run_demo(preset: str = "paper-8", out_dir: str = "out/demo", seed: int = 0, every: int = 20, **overrides) -> dict:
    """Run the demo; returns {policy: {"t": [...], "D_dB": [...], "M_dB": [...], "active": [...], "final": {...}}}
    (one entry per control step, t in seconds; ``active`` = UAVs with a weight > 0; ``final`` = the beam at the
    end of the episode, which the table's last row and the beam figure show) and writes two PNGs."""
    cfg = load_env_config(preset, **overrides)
    out = check_folder(out_dir, "--out")
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    cores = {}
    for name in POLICIES:
        core = SwarmCore(cfg, n_envs=1, seed=seed)
        core.reset(seed=seed)  # same swarm and same wind for every weighting
        rows = {"t": [], "D_dB": [], "M_dB": [], "active": []}
        for step in range(cfg.max_cycles):
            w = _weights(name, core, cfg)
            core.step(w)
            m = core.metrics
            rows["t"].append(float(core.t[0]) - cfg.dt)  # the instant the beam was measured
            rows["D_dB"].append(float(m.D_dB[0]))
            rows["M_dB"].append(float(m.M_dB[0]))
            rows["active"].append(int((w[0] > 0).sum()))
        # the end of the episode: the weighting's beam at the final positions (the figure's "after")
        w = _weights(name, core, cfg)
        m = core.measure(core.positions, w, core.action_penalty(None))
        rows["final"] = {"t": float(core.t[0]), "D_dB": float(m.D_dB[0]), "M_dB": float(m.M_dB[0]),
                         "active": int((w[0] > 0).sum()), "weights": w}
        results[name] = rows
        cores[name] = core
    sampler = cores["static"].sampler.describe()
    print(f"preset {preset}: N={cfg.n_uavs}, wind={cfg.wind} {cfg.wind_speed} m/s, motion={cfg.motion}, "
          f"seed={seed}; D exact (sphere) toward the base station, higher is better; M = max sidelobe level relative "
          f"to the beam on {sampler}, lower is better (M > 0 dB: a sidelobe stronger than the beam); (k) = UAVs "
          f"with a weight > 0")
    header = f"{'t (s)':>6} | " + " | ".join(f"{n:>10} D / M dB (k)" for n in results)
    print(header)
    print("-" * len(header))
    lone = []
    picks = list(range(0, cfg.max_cycles, every))
    for i in picks:
        cells = " | ".join(f"{results[n]['D_dB'][i]:8.2f} / {results[n]['M_dB'][i]:6.2f} ({results[n]['active'][i]:>2})"
                           for n in results)
        print(f"{results['static']['t'][i]:6.1f} | {cells}")
        lone += [(n, results[n]["t"][i]) for n in results if results[n]["active"][i] == 1]
    cells = " | ".join(f"{r['final']['D_dB']:8.2f} / {r['final']['M_dB']:6.2f} ({r['final']['active']:>2})"
                       for r in results.values())
    print(f"{results['static']['final']['t']:6.1f} | {cells}   <- end of the episode (the beam figure)")
    lone += [(n, r["final"]["t"]) for n, r in results.items() if r["final"]["active"] == 1]
    for n, t in lone:
        print(f"note: {n} at t = {t:.1f} s keeps one UAV on (the rest have cos delta <= 0): a single element "
              f"radiates the same power in every direction, so D = 0 dB and M = 0 dB exactly")
    print("mean over the episode: " + ", ".join(
        f"{n}: D {np.mean(r['D_dB']):.2f} dB, M {np.mean(r['M_dB']):.2f} dB" for n, r in results.items()))
    _plot(cfg, seed, cores, results, out)
    _plot_series(results, cfg, out)
    print(f"wrote {out / 'beam_before_after.png'} and {out / 'd_m_over_time.png'}")
    return results


def _plot(cfg, seed, cores, results, out: Path) -> None:
    """The beam before the wind and at the end of the episode per weighting: the table's first and last rows."""
    start = SwarmCore(cfg, n_envs=1, seed=seed)
    start.reset(seed=seed)
    s0 = results["static"]
    panels = [(f"before the wind, M {s0['M_dB'][0]:.2f} dB", *beam_window(start, weights=start.init_weights[0]),
               s0["D_dB"][0], 0.0)]
    for name, label in (("static", "static weights"), ("phase_rule", "phase rule"), ("oracle", "oracle")):
        f = results[name]["final"]
        panels.append((f"{label}, M {f['M_dB']:.2f} dB, {f['active']} UAVs on",
                       *beam_window(cores[name], weights=f["weights"][0]), f["D_dB"], f["t"]))
    beam_panels_figure(panels, out / "beam_before_after.png",
                       f"Beam around the base station (cyan +), {cfg.n_uavs} UAVs, {cfg.wind} wind at "
                       f"{cfg.wind_speed:g} m/s, seed {seed}; the numbers of the table's first and last rows")


def _plot_series(results: dict, cfg, out: Path) -> None:
    """D and M over the episode for the three weightings (the numbers of the printed table)."""
    plt = offscreen_pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), dpi=90)
    colors = {"static": "tab:red", "phase_rule": "tab:green", "oracle": "black"}
    for name, r in results.items():
        axes[0].plot(r["t"], r["D_dB"], color=colors[name], label=name)
        axes[1].plot(r["t"], r["M_dB"], color=colors[name], label=name)
    axes[0].set_ylabel("D toward the BS (dB), higher is better")
    axes[1].set_ylabel("max sidelobe level M (dB), lower is better")
    for ax in axes:
        ax.set_xlabel("time since deployment (s)")
        ax.grid(alpha=0.3)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    fig.suptitle(f"{cfg.n_uavs} UAVs, wind {cfg.wind} {cfg.wind_speed:g} m/s, motion {cfg.motion}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "d_m_over_time.png", bbox_inches="tight")
    plt.close(fig)


HELP_EPILOG = """\
examples:
  marl-vaa demo
  marl-vaa demo --preset paper-16 --set wind=dryden --set motion=hold --set wind_params.intensity=moderate

Writes OUT/beam_before_after.png (the beam around the BS before the wind and at the end for each
weighting) and OUT/d_m_over_time.png (D and M over the episode, the numbers of the printed table)."""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="marl-vaa demo", formatter_class=argparse.RawDescriptionHelpFormatter,
                                description="A swarm in the wind with three non-learning weightings (static, "
                                            "phase rule, oracle): prints D and M over time and writes two PNGs.",
                                epilog=HELP_EPILOG)
    p.add_argument("--preset", default="paper-8", help=f"scenario preset: {', '.join(preset_names())} (default: paper-8)")
    p.add_argument("--out", default="out/demo", metavar="DIR", help="folder for the PNGs (default: out/demo)")
    p.add_argument("--seed", type=int, default=0, help="seed of the swarm and the wind (default: 0)")
    p.add_argument("--every", type=int, default=20, help="print every k-th control step (default: 20, i.e. 10 s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override (YAML value), repeatable, e.g. --set wind=dryden (default: none)")
    from .train import DEFAULT_TORCH_THREADS

    p.add_argument("--threads", type=int, default=DEFAULT_TORCH_THREADS,
                   help=f"torch threads (default: {DEFAULT_TORCH_THREADS}; one swarm's tensors are small, and a second "
                        "thread on a busy 2-core machine made the demo about 8x slower)")
    a = p.parse_args(argv)
    for name, v in (("--every", a.every), ("--threads", a.threads)):
        if v < 1:
            raise SystemExit(f"marl-vaa demo: {name} must be >= 1, got {v}")
    torch.set_num_threads(a.threads)
    try:
        run_demo(a.preset, a.out, a.seed, every=a.every, **parse_overrides(a.set))
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"marl-vaa demo: {e}")


def parse_overrides(items) -> dict:
    """['wind=dryden', 'wind_params.intensity=moderate'] -> {'wind': 'dryden', 'wind_params': {...}} (YAML values);
    SystemExit with one line for a malformed item."""
    try:
        return parse_sets(items)
    except ValueError as e:
        raise SystemExit(str(e)) from None


if __name__ == "__main__":
    main()
