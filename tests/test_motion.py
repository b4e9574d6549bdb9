"""Tests of marl_vaa.motion: deployment, separation counting, drift and position-hold motion."""
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from marl_vaa.motion import (DriftMotion, HoldMotion, MixedMotion, check_packable, deploy_swarm, make_motion,
                             separation_violations)
from marl_vaa.wind import WindModel, make_wind


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def ones(b):
    return torch.ones(b, dtype=torch.bool)


class VerticalWind(WindModel):
    """Test helper: uniform vertical wind of ``speed`` m/s (sign from ``up``)."""

    def __init__(self, n_envs, n_uavs, up=1.0, **kw):
        super().__init__(n_envs, n_uavs, **kw)
        self.up = up

    def __call__(self, positions, t, dt, generator):
        w = torch.zeros_like(positions)
        w[..., 2] = self.up * self.speed[:, None]
        return w


# ----------------------------------------------------------------------------- deployment
def test_deploy_respects_dmin_and_ranges():
    B, N = 64, 16
    p = deploy_swarm(B, N, d_min=0.5, generator=gen(1))
    assert p.shape == (B, N, 3) and p.dtype == torch.float32
    assert float(p[..., 0].min()) >= 0 and float(p[..., 0].max()) <= 50
    assert float(p[..., 1].min()) >= 0 and float(p[..., 1].max()) <= 50
    assert float(p[..., 2].min()) >= 30 and float(p[..., 2].max()) <= 50
    assert int(separation_violations(p, 0.5).sum()) == 0
    # a demanding d_min that rejection still meets
    q = deploy_swarm(8, 16, d_min=8.0, generator=gen(2), z_range=(30, 50))
    d = torch.cdist(q, q) + 1e9 * torch.eye(16)
    assert float(d.min()) >= 8.0
    # uniformity: mean close to box centre (std of mean of 1024 U(0,50) = 0.45 m)
    assert abs(float(p[..., 0].mean()) - 25.0) < 2.0 and abs(float(p[..., 2].mean()) - 40.0) < 1.0


def test_deploy_determinism_and_failure():
    a = deploy_swarm(4, 8, generator=gen(7))
    b = deploy_swarm(4, 8, generator=gen(7))
    assert torch.equal(a, b)
    with pytest.raises(RuntimeError, match="d_min"):
        deploy_swarm(4, 16, d_min=20.0, z_range=(30, 50), generator=gen(0), max_tries=3)


def test_check_packable():
    check_packable(16, (0, 50), (0, 50), (30, 50), 0.5)
    with pytest.raises(ValueError, match="cannot place 16 UAVs with d_min=40"):
        check_packable(16, (0, 50), (0, 50), (30, 50), 40.0)
    with pytest.raises(ValueError, match="cannot place"):
        deploy_swarm(2, 1000, d_min=5.0, x_range=(0, 10), y_range=(0, 10), z_range=(40, 40), generator=gen())
    with pytest.raises(ValueError, match="d_min"):
        check_packable(4, (0, 1), (0, 1), (0, 1), -1.0)


def test_separation_violations_hand_example():
    p = torch.tensor([
        [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.45, 0.0], [10.0, 10.0, 10.0]],   # pairs (0,1), (0,2)
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],       # none
        [[5.0, 5.0, 5.0]] * 4,                                                      # all 6 pairs
        [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.25, 0.0]],     # exactly d_min is OK: 1
    ])
    v = separation_violations(p, 0.5)
    assert v.dtype == torch.long and v.tolist() == [2, 0, 6, 1]


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 7), st.floats(0.1, 3.0), st.integers(0, 10_000))
def test_separation_violations_matches_bruteforce(n, d_min, seed):
    p = torch.rand(3, n, 3, generator=gen(seed), dtype=torch.float64) * 3.0
    got = separation_violations(p, d_min).tolist()
    x = p.numpy()
    want = [sum(np.linalg.norm(x[b, i] - x[b, j]) < d_min for i in range(n) for j in range(i + 1, n))
            for b in range(3)]
    assert got == want


# ----------------------------------------------------------------------------- drift
def test_drift_constant_and_linear_shear_exact():
    B, N, dt, steps = 2, 8, 0.5, 20
    p0 = deploy_swarm(B, N, generator=gen(3))
    for name, params in (("constant", {}), ("shear", {"shear_rate": 0.05})):
        wind = make_wind(name, B, N, speed=torch.tensor([3.0, 7.0]), direction=torch.tensor([0.3, -2.0]), **params)
        mot = DriftMotion(B, N, substeps=3)
        wind.reset(ones(B), p0, gen())
        mot.reset(ones(B), p0)
        x, t = p0.clone(), torch.zeros(B)
        for _ in range(steps):
            x = mot.step(x, wind, t, dt, gen())
            t = t + dt
        T = dt * steps
        v = wind.speed[:, None]
        if name == "shear":
            v = v + 0.05 * p0[..., 2]
        expect = p0 + T * v[..., None] * wind.unit_along()[:, None, :]
        assert torch.allclose(x, expect, atol=1e-4), name


def test_drift_paper_turbulence_matches_integral():
    # x(T) - x(0) = [V_log T + (sigma/omega)(cos(phi) - cos(omega T + phi))] e_wind (Euler, fine substeps)
    B, N, dt, steps = 2, 4, 0.5, 20
    p0 = deploy_swarm(B, N, generator=gen(4))
    wind = make_wind("paper_turbulence", B, N, speed=4.0, sigma_V=1.0, omega=0.7)
    wind.reset(ones(B), p0, gen(5))
    mot = DriftMotion(B, N, substeps=50)
    x, t = p0.clone(), torch.zeros(B)
    for _ in range(steps):
        x = mot.step(x, wind, t, dt, gen())
        t = t + dt
    T, phi = dt * steps, wind.phase
    s = wind.mean_speed_at(p0[..., 2]) * T + (1.0 / 0.7) * (torch.cos(phi) - torch.cos(0.7 * T + phi))
    assert torch.allclose(x[..., 0] - p0[..., 0], s, atol=0.03)


def test_altitude_bounds_drift_and_hold():
    B, N = 2, 4
    p0 = deploy_swarm(B, N, generator=gen(6))
    for up in (1.0, -1.0):
        for mot in (DriftMotion(B, N), HoldMotion(B, N)):
            wind = VerticalWind(B, N, up=up, speed=40.0)
            mot.reset(ones(B), p0)
            x, t = p0.clone(), torch.zeros(B)
            for _ in range(20):
                x = mot.step(x, wind, t, 0.5, gen())
                t = t + 0.5
            bound = 50.0 if up > 0 else 30.0
            assert torch.allclose(x[..., 2], torch.full((B, N), bound)), (type(mot).__name__, up)
            if isinstance(mot, HoldMotion):
                assert torch.all(mot.velocity[..., 2] == 0)


# ----------------------------------------------------------------------------- hold
def test_hold_integral_removes_steady_offset():
    B, N, V = 2, 3, 5.0
    p0 = deploy_swarm(B, N, generator=gen(8))
    wind = make_wind("constant", B, N, speed=V, direction=1.0)
    drag_acc = 0.5 * 1.225 * 0.04 * V ** 2 / 1.5                  # 0.408 m/s^2 (0.6125 N / 1.5 kg)
    # PD only (integral_ratio = 0): steady offset a / omega_n^2 downwind (1.63 m at omega_n = 0.5)
    pd = HoldMotion(B, N, integral_ratio=0.0)
    pid = HoldMotion(B, N, trim=False)
    trimmed = HoldMotion(B, N)
    res, peak = {}, {}
    for label, mot in (("pd", pd), ("pid", pid), ("trim", trimmed)):
        mot.reset(ones(B), p0)
        x, t, pk = p0.clone(), torch.zeros(B), 0.0
        for _ in range(300):                                       # 150 s
            x = mot.step(x, wind, t, 0.5, gen())
            t = t + 0.5
            pk = max(pk, float((x - p0).norm(dim=-1).max()))
        res[label] = ((x - p0) * wind.unit_along()[:, None, :]).sum(-1)
        peak[label] = pk
    assert torch.allclose(res["pd"], torch.full((B, N), drag_acc / 0.5 ** 2), rtol=0.02)
    assert float(res["pid"].abs().max()) < 0.01                  # integral removes the offset
    assert peak["pid"] > 0.3                                       # after a step-wind transient
    assert peak["trim"] < 1e-3                                     # a trimmed craft stays put


def test_hold_residual_under_light_dryden():
    # Documented: 3-D RMS hover error 0.13-0.15 m (10-20 cm band) with default gains in 2 m/s mean wind +
    # light Dryden at 40 m. 256 UAVs x 90 s; spread between seeds ~ +-0.015 m -> test band 0.09-0.22 m.
    B, N = 32, 8
    g = gen(11)
    p0 = deploy_swarm(B, N, generator=g, z_range=(40, 40))
    wind = make_wind("dryden", B, N, speed=2.0, intensity="light")
    mot = make_motion("hold", B, N, z_range=(0, 100))
    wind.reset(ones(B), p0, g)
    mot.reset(ones(B), p0)
    x, t, err = p0.clone(), torch.zeros(B), []
    for k in range(200):
        x = mot.step(x, wind, t, 0.5, g)
        t = t + 0.5
        if k >= 20:
            err.append(x - p0)
    e = torch.stack(err)
    rms = float(e.pow(2).sum(-1).mean().sqrt())
    assert 0.09 < rms < 0.22, rms
    # and drift would have carried them ~200 m: hold is the realistic response
    assert float(e.norm(dim=-1).max()) < 1.5


def test_hold_reset_mask_and_drag_defaults():
    B, N = 3, 2
    m = HoldMotion(B, N)
    assert math.isclose(float(m.drag(torch.tensor([[[5.0, 0, 0]]]))[0, 0, 0]), 0.6125, rel_tol=1e-4)
    assert math.isclose(float(m.drag(torch.tensor([[[0, 10.0, 0]]]))[0, 0, 1]), 2.45, rel_tol=1e-4)
    p0 = deploy_swarm(B, N, generator=gen())
    m.reset(ones(B), p0)
    p1 = p0 + 1.0
    m.velocity += 1.0
    m.reset(torch.tensor([False, True, False]), p1)
    assert torch.equal(m.targets[1], p1[1]) and torch.equal(m.targets[0], p0[0])
    assert torch.all(m.velocity[1] == 0) and torch.all(m.velocity[0] == 1)


def test_motion_determinism():
    B, N = 4, 8
    outs = []
    for _ in range(2):
        g = gen(21)
        p0 = deploy_swarm(B, N, generator=g)
        wind = make_wind("random", B, N)
        mot = make_motion("hold", B, N)
        wind.reset(ones(B), p0, g)
        mot.reset(ones(B), p0)
        x, t = p0, torch.zeros(B)
        for _ in range(10):
            x = mot.step(x, wind, t, 0.5, g)
            t = t + 0.5
        outs.append(x)
    assert torch.equal(outs[0], outs[1])


@pytest.mark.parametrize("motion", ["drift", "hold", "mixed"])
@pytest.mark.parametrize("wind_name", ["constant", "dryden", "gust", "paper_turbulence", "shear"])
def test_extreme_wind_no_nan(motion, wind_name):
    B, N = 2, 16
    g = gen(1)
    p0 = deploy_swarm(B, N, generator=g)
    params = {"intensity": "severe"} if wind_name == "dryden" else {"gust_start": 0.0} if wind_name == "gust" else {}
    wind = make_wind(wind_name, B, N, speed=50.0, **params)
    mot = make_motion(motion, B, N)
    wind.reset(ones(B), p0, g)
    mot.reset(ones(B), p0)
    x, t = p0, torch.zeros(B)
    for _ in range(40):
        x = mot.step(x, wind, t, 0.5, g)
        t = t + 0.5
        assert torch.isfinite(x).all()
    assert float(x[..., 2].min()) >= 30 and float(x[..., 2].max()) <= 50


def test_motion_factory_errors():
    assert isinstance(make_motion("drift", 1, 2), DriftMotion)
    with pytest.raises(ValueError, match="allowed.*drift.*hold"):
        make_motion("teleport", 1, 2)
    for kw, word in (({"mass": -1.0}, "mass"), ({"omega_n": 0.0}, "omega_n"), ({"substeps": 0}, "substeps"),
                     ({"z_range": (50, 30)}, "z_range"), ({"a_max": float("inf")}, "a_max")):
        with pytest.raises(ValueError, match=word):
            make_motion("hold", 1, 2, **kw)


def test_mixed_motion_alternates_and_matches_hold_and_drift():
    """Env b's k-th episode drifts when b + k is odd; holding envs fly exactly HoldMotion, drifting envs
    exactly DriftMotion (the wind is evaluated once per substep for both)."""
    B, N, dt = 4, 8, 0.5
    p0 = deploy_swarm(B, N, generator=gen(5))
    runs = {}
    for name in ("mixed", "hold", "drift"):
        g = gen(9)
        wind = make_wind("dryden", B, N, speed=6.0, intensity="moderate")
        mot = make_motion(name, B, N)
        wind.reset(ones(B), p0, g)
        mot.reset(ones(B), p0)
        if name == "mixed":
            assert mot.drifting.tolist() == [False, True, False, True]
        x, t = p0, torch.zeros(B)
        for _ in range(12):
            x = mot.step(x, wind, t, dt, g)
            t = t + dt
        runs[name] = (x, mot.velocity.clone() if name != "drift" else None)
    x, v = runs["mixed"]
    assert torch.equal(x[0::2], runs["hold"][0][0::2]) and torch.equal(v[0::2], runs["hold"][1][0::2])
    assert torch.equal(x[1::2], runs["drift"][0][1::2])
    assert float((x[1::2] - p0[1::2]).norm(dim=-1).mean()) > 10 * float((x[0::2] - p0[0::2]).norm(dim=-1).mean())
    mot = MixedMotion(B, N)
    mot.reset(ones(B), p0)
    mot.reset(torch.tensor([True, True, False, False]), p0)   # the first two envs start their second episode
    assert mot.drifting.tolist() == [True, False, False, True]
