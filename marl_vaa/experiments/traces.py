"""Episode traces for the figures: one evaluation episode with a policy, the swarm's positions, D per
step and the beam window before the wind, degraded and recovered."""

from __future__ import annotations

import numpy as np
import torch

from ..config import load_env_config
from ..envs.vector import SwarmVectorEnv
from ..physics import directivity
from ..physics.pattern import beam_window


@torch.no_grad()
def episode_trace(policy, cfg, seed: int) -> dict:
    """One episode (env 0 of a 1-env vector env): positions [T+1, N, 3], D per step, and beam windows
    before the wind (t = 0, calibrated weights), degraded (static weights) and with ``policy`` at the last step.

    ``cfg``: the scenario's EnvConfig; ``seed``: the episode's seed. Positions in m, D in dB, times in s,
    beam windows as ``physics.pattern.beam_window`` returns them (offsets in rad, power in dB)."""
    cfg = load_env_config(cfg, info_oracle=False, action_mode="continuous")
    T = cfg.max_cycles
    venv = SwarmVectorEnv(cfg, num_envs=1, seed=seed)
    obs, state, _ = venv.reset(seed=seed)
    core = venv.core

    def d_db(w):
        c, u0 = core.bs_direction(core.positions)
        rel = (core.positions - c.unsqueeze(1)).double()
        d = directivity(rel, torch.polar(w.double().unsqueeze(0), core.phases.double()), u0.double(), cfg.wavelength)
        return float(10 * torch.log10(d.clamp_min(1e-3))[0])

    out = {"t": [], "positions": [core.positions[0].cpu().clone().numpy()], "u0": [], "D_dB": []}
    off, before = beam_window(core, 0, weights=core.init_weights[0])
    out["offsets"], out["before"], out["before_D"] = off, before, d_db(core.init_weights[0])
    policy.reset(1, device=core.device)
    starts = torch.ones(1, device=core.device)
    for t in range(T):
        w = policy.act(obs, state, core, starts).to(core.dtype)
        out["u0"].append(core.bs_direction(core.positions)[1][0].cpu().numpy())
        if t == T - 1:
            out["degraded"] = beam_window(core, 0, weights=core.init_weights[0])[1]
            out["degraded_D"] = d_db(core.init_weights[0])
            out["after"] = beam_window(core, 0, weights=w[0])[1]
            out["after_D"] = d_db(w[0])
            out["beam_t"] = float(core.t[0])
        obs, state, r, term, trunc, info = venv.step(w)
        out["t"].append((t + 1) * cfg.dt)
        out["D_dB"].append(float(info["D_dB"][0]))
        if t < T - 1:
            out["positions"].append(core.positions[0].cpu().clone().numpy())
    out["positions"] = np.stack(out["positions"])
    return out


