"""The paper's initial values measured on our swarms: D and M of calibrated swarms at t = 0, the
paper's way and exactly (docs/model.md section 9)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional

import torch

from ..config import load_env_config
from ..core import SwarmCore
from ..physics import GridSampler, directivity, make_sampler, max_sidelobe_level
from ..runio import write_json
from .cells import digest, env_key, read_cached
from .spec import Experiment

# the values the paper reports for its initial calibrated swarms, by swarm size (dB)
PAPER_REPORTED = {8: {"D_dB": 8.25, "M_dB": -1.07}, 16: {"D_dB": 15.0, "M_dB": -3.5}}


def _locate(exp: Experiment, preset: str, out: Path):
    cfg = load_env_config(preset, dtype="float64", info_oracle=False)
    key = {"env": env_key(cfg), "swarms": exp.paper_swarms, "seed": exp.paper_seed, "refined": exp.refined().describe(),
           "version": 2}
    return cfg, key, Path(out) / "cells" / "paper_values" / f"{preset}-{digest(key)}.json"


def cached_paper_values(exp: Experiment, preset: str, out: Path) -> Optional[dict]:
    """The paper values of ``preset`` already measured into ``out`` (None when not measured or not asked for)."""
    if exp.paper_swarms == 0:
        return None
    return read_cached(_locate(exp, preset, out)[2])


def paper_values(exp: Experiment, preset: str, out: Path, log: Callable[[str], None] = print) -> Optional[dict]:
    """D and M (dB) of ``exp.paper_swarms`` initial calibrated swarms (t = 0 optimum) of ``preset``, measured the
    paper's way (upper-hemisphere D, 1-degree grid M) and exactly (sphere D, refined M). Cached as JSON
    under ``<out>/cells/paper_values``; None when ``paper_values.swarms`` is 0."""
    if exp.paper_swarms == 0:
        return None
    cfg, key, path = _locate(exp, preset, out)
    cached = read_cached(path)
    if cached is not None:
        return cached
    rs = exp.refined()
    t0 = time.perf_counter()
    core = SwarmCore(cfg, n_envs=exp.paper_swarms, seed=exp.paper_seed)
    core.reset()
    c, u0 = core.bs_direction(core.positions)
    rel = core.positions - c.unsqueeze(1)
    a = torch.polar(core.init_weights, core.phases)
    db = lambda x: (10 * torch.log10(x.clamp_min(1e-30))).tolist()
    vals = {
        "D_sphere_dB": db(directivity(rel, a, u0, cfg.wavelength, domain="sphere")),
        "D_hemisphere_dB": db(directivity(rel, a, u0, cfg.wavelength, domain="upper_hemisphere")),
        "M_grid1_dB": max_sidelobe_level(rel, a, u0, cfg.wavelength, sampler=GridSampler(1.0)).tolist(),
        "M_train_sampler_dB": max_sidelobe_level(rel, a, u0, cfg.wavelength,
                                                 sampler=make_sampler(cfg.sampler, **cfg.sampler_params)).tolist(),
        "M_refined_dB": max_sidelobe_level(rel, a, u0, cfg.wavelength, sampler=rs).tolist(),
    }
    data = {"preset": preset, "n_uavs": cfg.n_uavs, "key": key, "values": vals,
            "train_sampler": make_sampler(cfg.sampler, **cfg.sampler_params).describe(), "seconds": time.perf_counter() - t0}
    write_json(path, data)
    log(f"[paper] {preset}: {exp.paper_swarms} swarms measured in {data['seconds']:.0f} s")
    return data
