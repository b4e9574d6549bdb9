"""Accuracy and cost of the sidelobe samplers (and of the directivity closed form) on the paper's geometry.

    python -m marl_vaa.bench.sidelobes [--swarms K] [--variants] [--repeats R] [--threads T] [--json PATH]
                                       [--fine-grid] [--converge POINTS]

For N = 8 and 16 UAVs on K random paper-geometry swarms (x, y uniform in [0, 50] m, z in [30, 50] m,
d_min 0.5 m, lambda 0.1 m, BS at (325, 25, 0) m, phases calibrated with ``steering_phases`` and the
centroid as phase centre, uniform unit amplitudes) it measures the maximum sidelobe level M with

- ``fibonacci``: FibonacciSampler(4096) (training-grade),
- ``grid1``: GridSampler(1 deg) (the paper's kind), ``grid0.1``: GridSampler(0.1 deg) with --fine-grid,
- ``refined``: RefinedSampler() with its default parameters (evaluation-grade),
- ``dense@4M/1024``: DenseSampler() (the dense search that was the refined sampler's algorithm before;
  its cost is the baseline of the refined sampler's),
- with ``--variants``: RefinedSampler at the VARIANTS settings (accuracy / cost trade-off),
- ``reference``: DenseSampler(coarse_points=1<<24, top_k=1024), the brute-force dense reference,

reports the mean M of each, the error against the reference (mean and max, dB) and each sampler's
wall time per evaluation. With ``--repeats R`` the samplers in TIMED are evaluated R times more per
swarm, interleaved, and the best wall and CPU time is reported (the machine's load average is
recorded too). With ``--converge P`` it re-runs the reference at P coarse points on the first swarm of
each N to check that it has converged. It also measures the closed-form sphere
directivity against 1-degree quadrature and the upper-hemisphere offset (closed form and 0.5-degree
quadrature). Writes a markdown report (``--doc``, default docs/sidelobe_accuracy.md).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import shlex
import sys
import time

import torch

from ..motion import deploy_swarm
from ..physics import (
    FibonacciSampler,
    GridSampler,
    RefinedSampler,
    directivity,
    directivity_quadrature,
    max_sidelobe_level,
    steering_phases,
    to_db,
)
from ..physics.sidelobes import DenseSampler

WAVELENGTH = 0.1
BS = (325.0, 25.0, 0.0)
REFERENCE = dict(coarse_points=1 << 24, top_k=1024)
# --variants: other RefinedSampler settings, to show the accuracy / cost trade-off of the default;
# "refined@4M-floor" is what configs written for the dense default (coarse_points 1<<22) now get
VARIANTS = {"refined@1.5/256": dict(spacing=1.5, top_k=256), "refined@1.25/512": dict(spacing=1.25, top_k=512),
            "refined@0.7/2048": dict(spacing=0.7, top_k=2048),
            "refined@4M-floor": dict(coarse_points=1 << 22, top_k=1024, rounds=40)}
# --repeats: samplers timed best-of-R, interleaved
TIMED = ("fibonacci", "grid1", "refined", "dense@4M/1024")


def paper_swarm(n_uavs: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(positions (N, 3) m, calibrated uniform excitations (N,), BS direction (3,)), float64."""
    g = torch.Generator().manual_seed(int(seed))
    r = deploy_swarm(1, n_uavs, generator=g, dtype=torch.float64)[0]
    c = r.mean(0)
    u0 = torch.tensor(BS, dtype=torch.float64) - c
    u0 = u0 / torch.linalg.norm(u0)
    ph = steering_phases(r, u0, WAVELENGTH, reference=c)
    return r, torch.polar(torch.ones_like(ph), ph), u0


def _timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def run(n_swarms: int, fine_grid: bool, converge: int | None, seed: int, variants: bool = False, repeats: int = 0,
        log=print) -> dict:
    samplers = {
        "fibonacci": FibonacciSampler(4096),
        "grid1": GridSampler(1.0),
        **({"grid0.1": GridSampler(0.1)} if fine_grid else {}),
        "refined": RefinedSampler(),
        "dense@4M/1024": DenseSampler(),
        **({k: RefinedSampler(**v) for k, v in VARIANTS.items()} if variants else {}),
        "reference": DenseSampler(**REFERENCE),
    }
    out = {"samplers": {k: (v.describe()) for k, v in samplers.items()}, "per_n": {}, "repeats": repeats}
    for n in (8, 16):
        rows = []
        for s in range(n_swarms):
            r, a, u0 = paper_swarm(n, seed + 1000 * n + s)
            row = {"seed": seed + 1000 * n + s, "M_db": {}, "time_s": {}, "best_time_s": {}, "best_cpu_s": {}}
            for name, smp in samplers.items():
                m, dt, _ = _timed(lambda: float(max_sidelobe_level(r, a, u0, WAVELENGTH, sampler=smp)))
                row["M_db"][name], row["time_s"][name] = m, dt
            for _ in range(repeats):  # interleaved: every timed sampler once per round
                for name in TIMED:
                    m, dt, dc = _timed(lambda: float(max_sidelobe_level(r, a, u0, WAVELENGTH, sampler=samplers[name])))
                    if m != row["M_db"][name]:
                        raise RuntimeError(f"{name} is not deterministic: {m} != {row['M_db'][name]}")
                    row["best_time_s"][name] = min(dt, row["best_time_s"].get(name, math.inf))
                    row["best_cpu_s"][name] = min(dc, row["best_cpu_s"].get(name, math.inf))
            d_sph = float(to_db(directivity(r, a, u0, WAVELENGTH)))
            d_q1 = float(to_db(directivity_quadrature(r, a, u0, WAVELENGTH, step_deg=1.0)))
            d_hem = float(to_db(directivity(r, a, u0, WAVELENGTH, domain="upper_hemisphere")))
            d_hq = float(to_db(directivity_quadrature(r, a, u0, WAVELENGTH, step_deg=0.5, domain="upper_hemisphere")))
            row["D_db"] = {"sphere": d_sph, "quad1": d_q1, "hemisphere": d_hem, "hemisphere_quad05": d_hq}
            if converge and s == 0:
                smp = DenseSampler(coarse_points=int(converge), top_k=REFERENCE["top_k"])
                m, dt, _ = _timed(lambda: float(max_sidelobe_level(r, a, u0, WAVELENGTH, sampler=smp)))
                row["converge"] = {"sampler": smp.describe(), "M_db": m, "time_s": dt}
            rows.append(row)
            log(f"N={n} swarm {s}: " + ", ".join(f"{k} {v:+.3f} dB ({row['time_s'][k]:.2f} s)"
                                                for k, v in row["M_db"].items())
                + (f"; converge {row['converge']['M_db']:+.3f} dB" if "converge" in row else ""))
        err = [row["M_db"]["reference"] - row["M_db"]["refined"] for row in rows]
        errors = {k: [row["M_db"]["reference"] - row["M_db"][k] for row in rows] for k in samplers}
        summary = {
            "error_vs_reference_db": {k: {"mean": sum(e) / len(e), "max": max(e, key=abs)} for k, e in errors.items()},
            "mean_M_db": {k: sum(row["M_db"][k] for row in rows) / len(rows) for k in samplers},
            "mean_time_s": {k: sum(row["time_s"][k] for row in rows) / len(rows) for k in samplers},
            "best_time_s": {k: [row["best_time_s"][k] for row in rows] for k in (TIMED if repeats else ())},
            "best_cpu_s": {k: [row["best_cpu_s"][k] for row in rows] for k in (TIMED if repeats else ())},
            "refined_error_db": {"mean": sum(err) / len(err), "max": max(err, key=abs)},
            "closed_vs_quad1_db": {"mean": sum(abs(row["D_db"]["sphere"] - row["D_db"]["quad1"]) for row in rows) / len(rows),
                                   "max": max(abs(row["D_db"]["sphere"] - row["D_db"]["quad1"]) for row in rows)},
            "mean_D_db": {k: sum(row["D_db"][k] for row in rows) / len(rows) for k in rows[0]["D_db"]},
            "hemisphere_offset_db": sum(row["D_db"]["hemisphere"] - row["D_db"]["sphere"] for row in rows) / len(rows),
            "hemisphere_closed_vs_quad05_max_db": max(abs(row["D_db"]["hemisphere"] - row["D_db"]["hemisphere_quad05"])
                                                      for row in rows),
        }
        out["per_n"][str(n)] = {"swarms": rows, "summary": summary}
    return out


def markdown(res: dict, command: str) -> str:
    names = list(res["samplers"])
    lines = [
        "# Sidelobe sampler accuracy on the paper's geometry",
        "",
        f"Produced by `{command}` on {res['date']} ({res['machine']}, nproc = {res['nproc']}, "
        f"torch {res['torch']}, {res['threads']} torch threads; 1/5/15-min load average "
        f"{'/'.join(f'{x:.1f}' for x in res['load_start'])} at the start and "
        f"{'/'.join(f'{x:.1f}' for x in res['load_end'])} at the end). Each swarm: x, y uniform in [0, 50] m, "
        "z in [30, 50] m, d_min 0.5 m, lambda 0.1 m, BS at (325, 25, 0) m, phases from `steering_phases` "
        "with the initial centroid as reference, uniform unit amplitudes (the t = 0 state), main lobe = "
        f"first-null region (`mainlobe=None`). {res['n_swarms']} swarms per N, float64.",
        "",
        "Samplers: " + "; ".join(f"`{k}` = {v}" for k, v in res["samplers"].items()) + ".",
        "",
        "## Maximum sidelobe level M (mean over swarms, dB) and wall time per evaluation (s)",
        "",
        "| N | sampler | mean M (dB) | error vs reference, mean (dB) | error vs reference, max (dB) | mean time (s) |",
        "|---|---|---|---|---|---|",
    ]
    for n, block in res["per_n"].items():
        s = block["summary"]
        for k in names:
            e = s["error_vs_reference_db"][k]
            lines.append(f"| {n} | {k} | {s['mean_M_db'][k]:+.3f} | {e['mean']:.3f} | {e['max']:.3f} | "
                         f"{s['mean_time_s'][k]:.2f} |")
    lines += ["", "error = M(reference) - M(sampler), >= 0 when the reference found a higher lobe. Times are wall "
              "times of one evaluation on a shared machine (other jobs were running): compare them within a column "
              "only roughly.", ""]
    if res.get("repeats"):
        lines += [f"## Cost per evaluation: best of {res['repeats']} interleaved evaluations per swarm (s)", "",
                  "Each round evaluates every sampler below once on the same swarm; wall = best wall time, CPU = best "
                  "process CPU time (less sensitive to other jobs on the machine). Median and worst over the swarms.", "",
                  "| N | sampler | wall, median (s) | wall, worst (s) | CPU, median (s) | CPU, worst (s) |",
                  "|---|---|---|---|---|---|"]
        for n, block in res["per_n"].items():
            s = block["summary"]
            for k in s["best_time_s"]:
                w, c = sorted(s["best_time_s"][k]), sorted(s["best_cpu_s"][k])
                lines.append(f"| {n} | {k} | {w[len(w) // 2]:.3f} | {w[-1]:.3f} | {c[len(c) // 2]:.3f} | {c[-1]:.3f} |")
        lines.append("")
        for n, block in res["per_n"].items():
            s = block["summary"]
            ratio = sorted(d / r for d, r in zip(s["best_time_s"]["dense@4M/1024"], s["best_time_s"]["refined"]))
            lines.append(f"N = {n}: speed-up of refined over dense@4M/1024 (ratio of best wall times, per swarm): "
                         f"min {ratio[0]:.1f}x, median {ratio[len(ratio) // 2]:.1f}x.")
        lines.append("")
    lines += [
              "## Per swarm (M, dB)", "", "| N | seed | " + " | ".join(names) + " | convergence check |",
              "|---|---|" + "---|" * (len(names) + 1)]
    for n, block in res["per_n"].items():
        for row in block["swarms"]:
            conv = (f"{row['converge']['sampler']}: {row['converge']['M_db']:+.3f} ({row['converge']['time_s']:.0f} s)"
                    if "converge" in row else "")
            lines.append(f"| {n} | {row['seed']} | " + " | ".join(f"{row['M_db'][k]:+.3f}" for k in names) + f" | {conv} |")
    lines += ["", "## Directivity: closed form vs quadrature, hemisphere offset (dB)", "",
              "| N | D sphere closed (mean) | D 1-deg quadrature (mean) | max abs(closed - quad 1 deg) | "
              "D upper hemisphere closed (mean) | hemisphere offset (mean) | max abs(hemisphere closed - quad 0.5 deg) |",
              "|---|---|---|---|---|---|---|"]
    for n, block in res["per_n"].items():
        s = block["summary"]
        lines.append(f"| {n} | {s['mean_D_db']['sphere']:.3f} | {s['mean_D_db']['quad1']:.3f} | "
                     f"{s['closed_vs_quad1_db']['max']:.3f} | {s['mean_D_db']['hemisphere']:.3f} | "
                     f"{s['hemisphere_offset_db']:+.3f} | {s['hemisphere_closed_vs_quad05_max_db']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m marl_vaa.bench.sidelobes", description=__doc__.split("\n")[0])
    p.add_argument("--swarms", type=int, default=5, help="random swarms per N (default 5)")
    p.add_argument("--json", default=None, help="also write the raw results as JSON here")
    p.add_argument("--doc", default="docs/sidelobe_accuracy.md", help="markdown report path ('' to skip)")
    p.add_argument("--fine-grid", action="store_true", help="also run GridSampler(0.1 deg) (slow)")
    p.add_argument("--converge", type=int, default=None, metavar="POINTS",
                   help="re-run the reference with this many coarse points on the first swarm of each N")
    p.add_argument("--variants", action="store_true",
                   help="also run RefinedSampler at the VARIANTS settings (accuracy / cost trade-off)")
    p.add_argument("--repeats", type=int, default=0, metavar="R",
                   help="also time the samplers in TIMED R more times per swarm, interleaved (best of R)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own choice)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.swarms < 1:
        p.error("--swarms must be >= 1")
    if args.repeats < 0:
        p.error("--repeats must be >= 0")
    if args.threads is not None:
        if args.threads < 1:
            p.error("--threads must be >= 1")
        torch.set_num_threads(args.threads)
    load_start = os.getloadavg()
    res = run(args.swarms, args.fine_grid, args.converge, args.seed, args.variants, args.repeats,
              log=lambda s: print(s, flush=True))
    res.update(date=_dt.date.today().isoformat(), nproc=os.cpu_count(), machine=platform.machine() + " " + platform.system(),
               torch=torch.__version__, threads=torch.get_num_threads(), n_swarms=args.swarms,
               load_start=load_start, load_end=os.getloadavg())
    command = "python -m marl_vaa.bench.sidelobes " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    res["command"] = command.strip()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    md = markdown(res, res["command"])
    if args.doc:
        os.makedirs(os.path.dirname(args.doc) or ".", exist_ok=True)
        with open(args.doc, "w") as f:
            f.write(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
