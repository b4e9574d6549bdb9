"""The compiled sidelobe kernel gives the eager measurement's M (float rounding apart) wherever it is used."""

import math

import pytest
import torch

from marl_vaa.config import EnvConfig
from marl_vaa.envs import SwarmVectorEnv
from marl_vaa.physics import fused
from marl_vaa.physics.beam import BeamMeter
from marl_vaa.physics.sidelobes import make_sampler


def _meters(sampler, params, dtype):
    s = make_sampler(sampler, **params)
    dirs = s.directions("cpu", dtype)
    anti = bool(getattr(s, "antipodal", False))
    bs = torch.tensor([325.0, 25.0, 0.0], dtype=dtype)
    return (BeamMeter(dirs, anti, 0.1, bs), BeamMeter(dirs, anti, 0.1, bs, kernel="compiled"))


@pytest.mark.parametrize("n, sampler, params, dtype", [
    (8, "fibonacci", {"n_points": 1024, "antipodal": True}, torch.float32),   # unrolled sum, antipodal layout
    (fused.UNROLL_MAX_N + 3, "fibonacci", {"n_points": 1024, "antipodal": True}, torch.float32),  # reduction
    (6, "grid", {"step_deg": 6.0}, torch.float64),                            # plain layout, double precision
    (fused.UNROLL_MAX_N + 2, "grid", {"step_deg": 6.0}, torch.float32),       # plain layout, reduction
])
def test_compiled_sidelobe_ratio_matches_eager(n, sampler, params, dtype):
    g = torch.Generator().manual_seed(1)
    B = 5
    pos = torch.tensor([25.0, 25.0, 40.0], dtype=dtype) + 3.0 * torch.randn(B, n, 3, generator=g, dtype=dtype)
    phases = 2 * math.pi * torch.rand(B, n, generator=g, dtype=dtype)
    w = torch.rand(B, n, generator=g, dtype=dtype)
    w[0] = 0.0  # a silent swarm counts as M = 1 on both paths
    mainlobe = torch.full((B, 16), 0.05, dtype=dtype)
    eager, compiled = _meters(sampler, params, dtype)
    out = []
    for meter in (eager, compiled):
        rel, u0, _ = meter.geometry(pos)
        p0 = torch.rand(B, generator=torch.Generator().manual_seed(2), dtype=dtype) * n * n
        terms = meter.sidelobe_terms(rel, u0, phases, mainlobe)
        out.append((meter.sidelobe_ratio(rel, u0, phases, w, p0, mainlobe),
                    meter.sidelobe_ratio(rel, u0, phases, w, p0, mainlobe, terms)))
    (e, e_t), (c, c_t) = out
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    assert e[0] == c[0] == 1.0
    torch.testing.assert_close(c, e, rtol=tol, atol=0.0)
    torch.testing.assert_close(c_t, e_t, rtol=tol, atol=0.0)
    assert compiled.sidelobe_terms(*compiled.geometry(pos)[:2], phases, mainlobe).cos is None


@pytest.mark.parametrize("preset", ["paper-8", "realistic-8"])
def test_env_with_compiled_kernel_tracks_eager(preset):
    """Same D to the last bit, M within 1e-3 dB over 2 episodes' worth of steps (auto-reset included), both timings."""
    runs = {}
    for kernel in ("eager", "compiled"):
        env = SwarmVectorEnv(num_envs=3, seed=4, preset=preset, sidelobe_kernel=kernel, max_cycles=10)
        env.reset(seed=4)
        g = torch.Generator().manual_seed(0)
        d, m = [], []
        for _ in range(20):
            env.step(torch.rand(3, env.core.N, generator=g))
            d.append(env.core.metrics.D_dB.clone())
            m.append(env.core.metrics.M_dB.clone())
        runs[kernel] = torch.stack(d), torch.stack(m)
    assert torch.equal(runs["eager"][0], runs["compiled"][0])
    assert (runs["eager"][1] - runs["compiled"][1]).abs().max() < 1e-3


def test_unknown_kernel_is_one_clear_error():
    with pytest.raises(ValueError, match=r"unknown sidelobe_kernel 'fast'; allowed: eager, compiled"):
        EnvConfig(sidelobe_kernel="fast").validate()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_compiled_kernel_on_cuda_matches_eager():
    runs = {}
    for kernel in ("eager", "compiled"):
        env = SwarmVectorEnv(num_envs=64, seed=3, preset="paper-16", sidelobe_kernel=kernel, device="cuda")
        env.reset(seed=3)
        g = torch.Generator(device="cuda").manual_seed(0)
        m = []
        for _ in range(5):
            env.step(torch.rand(64, 16, generator=g, device="cuda"))
            m.append(env.core.metrics.M_dB.clone())
        runs[kernel] = torch.stack(m)
    assert (runs["eager"] - runs["compiled"]).abs().max() < 1e-3


def _inputs(n, dtype=torch.float64, seed=0, B=3):
    g = torch.Generator().manual_seed(seed)
    pos = torch.tensor([25.0, 25.0, 40.0], dtype=dtype) + 3.0 * torch.randn(B, n, 3, generator=g, dtype=dtype)
    return pos, 2 * math.pi * torch.rand(B, n, generator=g, dtype=dtype), torch.rand(B, n, generator=g, dtype=dtype)


def test_compiled_kernel_is_differentiable_like_eager():
    """The gradient learner differentiates M through the measurement: both kernels give the same dM/dw."""
    eager, compiled = _meters("fibonacci", {"n_points": 512, "antipodal": True}, torch.float64)
    pos, phases, w0 = _inputs(5)
    mainlobe = torch.full((3, 16), 0.05, dtype=torch.float64)
    grads = []
    for meter in (eager, compiled):
        w = w0.clone().requires_grad_(True)
        rel, u0, _ = meter.geometry(pos)
        p0 = (w * torch.cos(phases)).sum(-1) ** 2 + (w * torch.sin(phases)).sum(-1) ** 2
        meter.sidelobe_ratio(rel, u0, phases, w, p0, mainlobe).log().sum().backward()
        grads.append(w.grad)
    torch.testing.assert_close(grads[1], grads[0], rtol=1e-9, atol=1e-12)


def test_many_swarm_sizes_in_one_process_fall_back_instead_of_failing(monkeypatch):
    """Past the recompile limit a new shape runs the same function uncompiled: same M, no error."""
    monkeypatch.setattr(fused, "RECOMPILE_LIMIT", 1)
    eager, compiled = _meters("fibonacci", {"n_points": 256, "antipodal": True}, torch.float64)
    mainlobe = torch.full((3, 16), 0.05, dtype=torch.float64)
    for n in (2, 3, 4):
        pos, phases, w = _inputs(n, seed=n)
        ms = []
        for meter in (eager, compiled):
            rel, u0, _ = meter.geometry(pos)
            ms.append(meter.sidelobe_ratio(rel, u0, phases, w, torch.ones(3, dtype=torch.float64), mainlobe))
        torch.testing.assert_close(ms[1], ms[0], rtol=1e-12, atol=0.0)


def test_a_meter_pickled_before_the_kernel_field_measures_eagerly():
    import pickle

    eager, _ = _meters("fibonacci", {"n_points": 256, "antipodal": True}, torch.float32)
    del eager.__dict__["kernel"]  # what a checkpoint written before the field holds
    old = pickle.loads(pickle.dumps(eager))
    assert old.kernel == "eager"
    pos, phases, w = _inputs(4, torch.float32)
    rel, u0, _ = old.geometry(pos)
    assert torch.isfinite(old.sidelobe_ratio(rel, u0, phases, w, torch.ones(3), torch.full((3, 16), 0.05))).all()


def test_a_mask_of_the_wrong_width_is_one_clear_error():
    _, compiled = _meters("grid", {"step_deg": 10.0}, torch.float64)
    pos, phases, w = _inputs(4)
    rel, _, _ = compiled.geometry(pos)
    with pytest.raises(ValueError, match=r"inside must have shape \(3, \d+\) \(envs, sampler directions\), got \(3, 1\)"):
        fused.sidelobe_max(rel, compiled._kU, phases, w, torch.zeros(3, 1, dtype=torch.bool), antipodal=False)
