"""What amplitude-only control can recover after the UAVs are displaced (the table of docs/model.md section 4).

    python -m marl_vaa.bench.amplitude_recovery [--swarms 200] [--seed 0] [--markdown PATH]

For N = 8 and 16 UAVs on random paper-geometry swarms (x, y uniform in [0, 50] m, z in [30, 50] m,
d_min 0.5 m, lambda 0.1 m, BS at (325, 25, 0) m), the phases are calibrated toward the BS from the
deployed positions (centroid as phase centre). Every UAV is then displaced by independent Gaussian
noise of standard deviation sigma (m) on each axis, and the sphere directivity D (dB, closed form) is
computed for

- ``uniform``: all amplitudes 1 (no recovery),
- ``oracle``: the amplitude oracle at the displaced positions (the best amplitudes in [0, 1]),
- ``phase_rule``: the local rule w_i = max(0, cos delta_i), with delta_i each element's true phase
  error at the BS after the displacement.

It prints (and with ``--markdown`` writes) the mean over the swarms of D in dB, with a 95% interval
of the mean. Deterministic for a given ``--seed``; one torch thread.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import torch

from ..motion import deploy_swarm
from ..physics import amplitude_oracle, directivity, phase_errors, phase_rule_weights, steering_phases, to_db

BS = (325.0, 25.0, 0.0)  #: base station (m), the presets' default
WAVELENGTH = 0.1  #: carrier wavelength (m), 3 GHz
SIGMAS = (0.02, 0.10)  #: per-axis displacement standard deviations (m)


def recovery_table(n_uavs: int, sigma: float, swarms: int, seed: int) -> dict[str, tuple[float, float]]:
    """Mean sphere D (dB) and 95% half-width over ``swarms`` random swarms of ``n_uavs`` UAVs, each UAV
    displaced by N(0, sigma^2) m per axis after calibration; keys ``uniform``, ``oracle``, ``phase_rule``."""
    g = torch.Generator().manual_seed(seed)
    dtype = torch.float64
    pos = deploy_swarm(swarms, n_uavs, d_min=0.5, generator=g, dtype=dtype)
    bs = torch.tensor(BS, dtype=dtype)
    c = pos.mean(-2)
    u0 = (bs - c) / (bs - c).norm(dim=-1, keepdim=True)
    phases = steering_phases(pos, u0, WAVELENGTH, reference=c)
    moved = pos + sigma * torch.randn(pos.shape, generator=g, dtype=dtype)
    rel = moved - moved.mean(-2, keepdim=True)
    delta = phase_errors(rel, phases, u0, WAVELENGTH)
    weights = {
        "uniform": torch.ones_like(phases),
        "oracle": amplitude_oracle(rel, phases, u0, WAVELENGTH)[0],
        "phase_rule": phase_rule_weights(delta),
    }
    out = {}
    for name, w in weights.items():
        d_db = to_db(directivity(rel, torch.polar(w, phases), u0, WAVELENGTH).clamp_min(1e-3))
        half = 1.96 * float(d_db.std(unbiased=True)) / math.sqrt(swarms)
        out[name] = (float(d_db.mean()), half)
    return out


def markdown(rows: list[tuple[int, float, dict]], swarms: int, seed: int) -> str:
    """The table as markdown: one row per (N, sigma), mean D (dB) ± 95% half-width."""
    lines = [f"Produced by `python -m marl_vaa.bench.amplitude_recovery --swarms {swarms} --seed {seed}`: "
             f"mean sphere directivity D (dB, higher is better) over {swarms} random swarms, ± 95% interval of the mean.",
             "", "| N | displacement sigma per axis | uniform weights | amplitude oracle | local rule w_i = max(0, cos delta_i) |",
             "|---|---|---|---|---|"]
    for n, sigma, r in rows:
        cells = " | ".join(f"{r[k][0]:.2f} ± {r[k][1]:.2f}" for k in ("uniform", "oracle", "phase_rule"))
        lines.append(f"| {n} | {sigma * 100:g} cm | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.amplitude_recovery",
                                description="Directivity that amplitude-only control recovers after displacement.")
    p.add_argument("--swarms", type=int, default=200, help="random swarms per row (default: 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--markdown", type=Path, default=None, help="also write the table to this file (default: print only)")
    a = p.parse_args(argv)
    if a.swarms < 2:
        p.error(f"--swarms must be >= 2, got {a.swarms}")
    torch.set_num_threads(1)
    rows = [(n, s, recovery_table(n, s, a.swarms, a.seed)) for n in (8, 16) for s in SIGMAS]
    text = markdown(rows, a.swarms, a.seed)
    print(text, end="")
    if a.markdown is not None:
        a.markdown.write_text(text)


if __name__ == "__main__":
    main()
