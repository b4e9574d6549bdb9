"""Tests of marl_vaa.wind against theory (MIL-F-8785C Dryden, profiles, 1-cosine gust)."""
import math

import pytest
import torch

from marl_vaa.wind import (W20_BY_INTENSITY, DrydenWind, RandomWind, WindModel, WindSchedule,
                           dryden_scales, make_wind, one_minus_cosine)

FT = 0.3048


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def ones(b):
    return torch.ones(b, dtype=torch.bool)


def flat_positions(B, N, z=40.0, seed=123, spread=50.0):
    g = gen(seed)
    p = torch.rand(B, N, 3, generator=g) * spread
    p[..., 2] = z
    return p


def components(w, model):
    """Split wind - mean into (u along, v across, w up) components [.., N]."""
    d = w - model.mean_uniform()
    ea, ec = model.unit_along()[:, None, :], model.unit_across()[:, None, :]
    return (d * ea).sum(-1), (d * ec).sum(-1), d[..., 2]


# ----------------------------------------------------------------------------- Dryden numbers
def test_dryden_scales_hand_values():
    # Hand computation, MIL-F-8785C low altitude, h in ft:
    # 30 m = 98.425 ft: f = 0.177 + 0.000823*98.425 = 0.258004
    #   L_u = 98.425 / f^1.2 = 500.21 ft = 152.46 m ; sigma_u/sigma_w = f^-0.4 = 1.7193
    # 50 m = 164.042 ft: f = 0.312006 ; L_u = 663.68 ft = 202.29 m ; f^-0.4 = 1.5934
    l_u, l_v, l_w, s_u, s_v, s_w = dryden_scales(torch.tensor([30.0, 50.0], dtype=torch.float64), 7.7)
    assert torch.allclose(l_u, torch.tensor([152.46, 202.29], dtype=torch.float64), rtol=2e-3)
    assert torch.allclose(l_v, l_u)
    assert torch.allclose(l_w, torch.tensor([30.0, 50.0], dtype=torch.float64), rtol=1e-9)
    assert torch.allclose(s_w, torch.tensor([0.77, 0.77], dtype=torch.float64))
    assert torch.allclose(s_u, torch.tensor([0.77 * 1.7193, 0.77 * 1.5934], dtype=torch.float64), rtol=2e-3)
    # docs/model.md, Appendix B4: L_u ~ 150-200 m at 30-50 m, light sigma_u ~ 1.2-1.3 m/s
    assert 150 < float(l_u[0]) < 205 and 150 < float(l_u[1]) < 205
    assert 1.2 < float(s_u[1]) < 1.35 and 1.2 < float(s_u[0]) < 1.35
    # intensities and the 10 ft clamp
    assert W20_BY_INTENSITY == {"light": 7.7, "moderate": 15.4, "severe": 23.2}
    _, _, l_w0, *_ = dryden_scales(torch.tensor([0.5]), 7.7)
    assert math.isclose(float(l_w0), 10 * FT, rel_tol=1e-6)


@pytest.mark.parametrize("intensity", ["light", "moderate", "severe"])
def test_dryden_variance_and_correlation_time(intensity):
    B, N, z, V, dt = 256, 16, 40.0, 10.0, 1.0
    m = DrydenWind(B, N, speed=V, direction=0.7, intensity=intensity, spatial_correlation=False)
    p = flat_positions(B, N, z)
    g = gen(1)
    m.reset(ones(B), p, g)
    t = torch.zeros(B)
    series = []
    for k in range(21):
        series.append(torch.stack(components(m(p, t + k * dt, dt, g), m), dim=-1))  # [B,N,3]
    s = torch.stack(series)                                                       # [T,B,N,3]
    l_u, _, l_w, s_u, _, s_w = dryden_scales(torch.tensor(z), W20_BY_INTENSITY[intensity])
    sig = torch.tensor([float(s_u), float(s_u), float(s_w)])
    # Variance: n = B*N = 4096 independent samples at a fixed time; relative std of a sample
    # variance is sqrt(2/n) = 2.2 %, so 9 % is a 4-sigma tolerance. Checked at the stationary
    # initial draw and after 20 steps (stationarity of the update).
    for k in (0, 20):
        var = s[k].reshape(-1, 3).var(dim=0)
        assert torch.allclose(var, sig ** 2, rtol=0.09), (k, var, sig ** 2)
    # Correlation time tau = L / V from the ensemble lag correlation rho(k) = exp(-k dt / tau).
    # Lags chosen near rho = 1/e: std error of rho ~ (1 - rho^2)/sqrt(n) = 0.014 -> ~4 % on tau;
    # tolerance 15 %. (A slip such as L/(2V) or the 0.00823 constant would be far outside.)
    for c, L, lag in ((0, float(l_u), 18), (1, float(l_u), 18), (2, float(l_w), 4)):
        x0, xk = s[0, ..., c].reshape(-1), s[lag, ..., c].reshape(-1)
        rho = torch.corrcoef(torch.stack([x0, xk]))[0, 1]
        tau_hat = -lag * dt / math.log(float(rho))
        assert math.isclose(tau_hat, L / V, rel_tol=0.15), (c, tau_hat, L / V)


def test_dryden_spatial_correlation():
    B, d, z = 4000, 60.0, 40.0
    p = torch.zeros(B, 2, 3)
    p[..., 2] = z
    p[:, 1, 0] = d
    l_u, _, l_w, *_ = dryden_scales(torch.tensor(z), 7.7)
    expect = [math.exp(-d / float(l_u))] * 2 + [math.exp(-d / float(l_w))]   # 0.717, 0.717, 0.223
    for corr in (True, False):
        m = DrydenWind(B, 2, speed=5.0, spatial_correlation=corr)
        g = gen(2)
        m.reset(ones(B), p, g)
        t = torch.zeros(B)
        for k in range(11):
            w = m(p, t + 0.5 * k, 0.5, g)
            if k in (0, 10):
                comps = components(w, m)
                for c in range(3):
                    rho = float(torch.corrcoef(comps[c].T)[0, 1])
                    # std error (1 - rho^2)/sqrt(4000) <= 0.016 -> 0.06 tolerance (~4 sigma)
                    target = expect[c] if corr else 0.0
                    assert abs(rho - target) < 0.06, (corr, k, c, rho, target)


def test_dryden_exact_update_and_reset_mask():
    B, N = 4, 3
    m = DrydenWind(B, N, speed=0.0)      # V = max(0, 1) = 1 m/s
    p = flat_positions(B, N)
    g = gen(3)
    m.reset(ones(B), p, g)
    x0 = m.state.clone()
    m(p, torch.zeros(B), 0.0, g)          # dt = 0: a = 1, b = 0 -> state unchanged
    assert torch.allclose(m.state, x0)
    mask = torch.tensor([True, False, True, False])
    m.reset(mask, p, g)
    assert torch.equal(m.state[~mask], x0[~mask])
    assert not torch.allclose(m.state[mask], x0[mask])


# ----------------------------------------------------------------------------- deterministic models
def test_constant_wind_vector():
    B, N = 3, 4
    m = make_wind("constant", B, N, speed=torch.tensor([1.0, 2.0, 3.0]), direction=math.pi / 2)
    w = m(flat_positions(B, N), torch.zeros(B), 0.5, gen())
    assert w.shape == (B, N, 3)
    assert torch.allclose(w[..., 1], torch.tensor([1.0, 2.0, 3.0])[:, None].expand(B, N))
    assert torch.allclose(w[..., 0], torch.zeros(B, N), atol=1e-6)
    assert torch.all(w[..., 2] == 0)


def test_shear_profiles():
    z = torch.tensor([[0.0, 6.096, 30.0, 50.0]])
    p = torch.zeros(1, 4, 3)
    p[..., 2] = z
    t = torch.zeros(1)
    lin = make_wind("shear", 1, 4, speed=3.0, shear_rate=0.02, direction=math.pi)
    w = lin(p, t, 0.5, gen())
    assert torch.allclose(w[0, :, 0], -torch.tensor([3.0, 3.12192, 3.6, 4.0]), atol=1e-5)
    log = make_wind("shear", 1, 4, speed=5.0, profile="log")
    z0, zr = 0.15 * FT, 20 * FT
    expect = [0.0] + [5.0 * math.log(zz / z0) / math.log(zr / z0) for zz in (6.096, 30.0, 50.0)]
    assert torch.allclose(log(p, t, 0.5, gen())[0, :, 0], torch.tensor(expect), rtol=1e-4)
    assert math.isclose(expect[2], 5.0 * 1.3257, rel_tol=1e-3)      # hand: ln(656.2)/ln(133.3) = 6.486/4.893
    pw = make_wind("shear", 1, 4, speed=5.0, profile="power", z_ref=10.0)
    expect = [5.0 * (zz / 10.0) ** (1 / 7) for zz in (0.0, 6.096, 30.0, 50.0)]
    assert torch.allclose(pw(p, t, 0.5, gen())[0, :, 0], torch.tensor(expect), rtol=1e-4)


def test_paper_turbulence_mean_and_amplitude():
    B, N = 2, 5
    m = make_wind("paper_turbulence", B, N, speed=4.0, sigma_V=0.8, omega=2 * math.pi / 10)
    p = flat_positions(B, N, z=40.0)
    g = gen(4)
    m.reset(ones(B), p, g)
    ts = torch.arange(0, 10, 0.05)                                  # one full period, 200 samples
    w = torch.stack([m(p, torch.full((B,), float(t)), 0.05, g)[..., 0] for t in ts])  # [T,B,N]
    mean = 4.0 * math.log(40 / (0.15 * FT)) / math.log(20 / 0.15)
    assert torch.allclose(w.mean(0), torch.full((B, N), mean), atol=1e-4)
    assert torch.allclose((w.amax(0) - w.amin(0)) / 2, torch.full((B, N), 0.8), atol=2e-3)
    # phases differ per UAV and are redrawn per episode
    ph = m.phase.clone()
    assert ph.std() > 0.3
    m.reset(ones(B), p, g)
    assert not torch.allclose(ph, m.phase)


def test_gust_shape():
    x = torch.tensor([-1.0, 0.0, 10.0, 20.0, 40.0, 100.0])
    v = one_minus_cosine(x, 3.0, 20.0)
    assert torch.allclose(v, torch.tensor([0.0, 0.0, 1.5, 3.0, 3.0, 3.0]), atol=1e-6)
    # front geometry: wind toward +y at 4 m/s, gust starts at t=5 at the upwind UAV (y=10)
    B, N = 1, 3
    m = make_wind("gust", B, N, speed=4.0, direction=math.pi / 2, gust_amplitude=2.0, gust_length=40.0,
                  gust_start=5.0)
    p = torch.tensor([[[0.0, 10.0, 40.0], [3.0, 30.0, 40.0], [0.0, 60.0, 35.0]]])
    m.reset(ones(1), p, gen())
    for t, xs in ((5.0, [0, -20, -50]), (10.0, [20, 0, -30]), (20.0, [60, 40, 10])):
        w = m(p, torch.tensor([t]), 0.5, gen())
        expect = 4.0 + one_minus_cosine(torch.tensor(xs, dtype=torch.float32), 2.0, 40.0)
        assert torch.allclose(w[0, :, 1], expect, atol=1e-5), (t, w)
        assert torch.allclose(w[0, :, 0], torch.zeros(3), atol=1e-5)
    assert torch.allclose(m(p, torch.tensor([10.0]), 0.5, gen())[0, 0, 1], torch.tensor(5.0))  # V_m/2 at d_m/2


def test_gust_random_start_in_range():
    m = make_wind("gust", 500, 2, gust_start=(10.0, 60.0))
    m.reset(ones(500), flat_positions(500, 2), gen())
    assert 10.0 <= float(m.t_start.min()) and float(m.t_start.max()) <= 60.0
    assert float(m.t_start.std()) > 10.0


# ----------------------------------------------------------------------------- composites
def test_schedule_switches_at_times():
    B, N = 2, 3
    a = make_wind("constant", B, N, speed=2.0)
    b = make_wind("constant", B, N, speed=6.0, direction=math.pi / 2)
    s = WindSchedule([(0.0, a), (10.0, b)])
    p = flat_positions(B, N)
    s.reset(ones(B), p, gen())
    w = s(p, torch.tensor([5.0, 15.0]), 0.5, gen())
    assert torch.allclose(w[0], torch.tensor([2.0, 0, 0]).expand(N, 3), atol=1e-6)
    assert torch.allclose(w[1], torch.tensor([0.0, 6.0, 0]).expand(N, 3), atol=1e-5)
    assert torch.allclose(s.speed, torch.tensor([2.0, 6.0]))
    s2 = make_wind("schedule", B, N, segments=[(0, "constant"), (50, "dryden", {"intensity": "severe"})], speed=3.0)
    assert isinstance(s2.models[1], DrydenWind) and s2.models[1].W20 == 23.2
    assert torch.allclose(s2.models[0].speed, torch.full((B,), 3.0))


def test_random_schedule_switches():
    B, N = 32, 2
    m = make_wind("random_schedule", B, N, types=["constant", "shear"], mean_dwell=5.0, speed=2.0)
    p = flat_positions(B, N)
    g = gen(5)
    m.reset(ones(B), p, g)
    actives = []
    for k in range(40):
        w = m(p, torch.full((B,), 0.5 * k), 0.5, g)
        ref_c = m.models[0](p, torch.zeros(B), 0.5, g)
        ref_s = m.models[1](p, torch.zeros(B), 0.5, g)
        ref = torch.where((m.active == 0)[:, None, None], ref_c, ref_s)
        assert torch.allclose(w, ref)
        actives.append(m.active.clone())
    a = torch.stack(actives)
    assert bool((a != a[0]).any(dim=0).float().mean() > 0.5)    # most envs switch within 20 s


def test_random_wind_type_and_speed():
    B, N = 64, 3
    m = RandomWind(B, N, types=("constant", "shear", "dryden"), speed_range=(2.0, 8.0))
    p = flat_positions(B, N)
    g = gen(6)
    m.reset(ones(B), p, g)
    assert set(m.type_index.tolist()) == {0, 1, 2}
    assert float(m.speed.min()) >= 2.0 and float(m.speed.max()) <= 8.0 and float(m.speed.std()) > 1.0
    w = m(p, torch.zeros(B), 0.5, g)
    c = m.type_index == 0
    assert torch.allclose(w[c][..., 0], m.speed[c][:, None].expand(-1, N))
    s = m.type_index == 1
    assert torch.allclose(w[s][..., 0], (m.speed[s][:, None] + 0.02 * p[s][..., 2]))
    # the core passes speed/direction to every model name
    r2 = make_wind("random", B, N, speed=5.0, direction=0.3)
    assert torch.allclose(r2.direction, torch.full((B,), 0.3))
    # partial reset keeps the other envs
    old_t, old_s = m.type_index.clone(), m.speed.clone()
    mask = torch.zeros(B, dtype=torch.bool)
    mask[:8] = True
    m.reset(mask, p, g)
    assert torch.equal(m.type_index[8:], old_t[8:]) and torch.equal(m.speed[8:], old_s[8:])
    assert not torch.equal(m.speed[:8], old_s[:8])


def test_random_wind_type_weights():
    """type_weights: each episode's type drawn with probability weight / sum; bad weights: one clear line."""
    from marl_vaa import load_env_config
    B, N = 4000, 2
    p = flat_positions(B, N)
    m = RandomWind(B, N, types=("constant", "dryden", "shear"), type_weights=[1, 3, 0])
    m.reset(ones(B), p, gen(7))
    share = torch.bincount(m.type_index, minlength=3).double() / B
    assert abs(float(share[1]) - 0.75) < 0.03 and float(share[2]) == 0.0
    for bad in ([1, 2], [1, -1, 1], [0, 0, 0], [1, float("nan"), 1], "ab"):
        with pytest.raises(ValueError, match="type_weights must be"):
            RandomWind(2, N, types=("constant", "dryden", "shear"), type_weights=bad)
    with pytest.raises(ValueError, match="wind_params for wind 'random'.*type_weights"):
        load_env_config(wind="random", wind_params={"types": ["constant", "dryden"], "type_weights": [1]})


# ----------------------------------------------------------------------------- robustness
ALL = ["constant", "shear", "paper_turbulence", "dryden", "gust", "random", "random_schedule"]


@pytest.mark.parametrize("name", ALL)
def test_seeding_determinism(name):
    B, N = 4, 8
    outs = []
    for _ in range(2):
        m = make_wind(name, B, N)
        p = flat_positions(B, N)
        g = gen(42)
        m.reset(ones(B), p, g)
        outs.append(torch.stack([m(p, torch.full((B,), 0.5 * k), 0.5, g) for k in range(5)]))
    assert torch.equal(outs[0], outs[1])


@pytest.mark.parametrize("name,params", [
    ("constant", {}), ("shear", {"profile": "log"}), ("shear", {"profile": "power"}), ("shear", {}),
    ("paper_turbulence", {}), ("dryden", {"intensity": "severe"}), ("gust", {"gust_start": 0.0}),
    ("random_schedule", {}),
])
def test_extreme_wind_finite(name, params):
    B, N = 3, 16
    m = make_wind(name, B, N, speed=50.0, **params)
    p = flat_positions(B, N)
    p[0, :, 2] = 0.0          # ground level and below z0 too
    g = gen()
    m.reset(ones(B), p, g)
    for k in range(20):
        w = m(p, torch.full((B,), 5.0 * k), 5.0, g)
        assert torch.isfinite(w).all()
    r = make_wind("random", B, N, speed_range=(50.0, 50.0))
    r.reset(ones(B), p, g)
    assert torch.isfinite(r(p, torch.zeros(B), 0.5, g)).all()


def test_factory_errors():
    with pytest.raises(ValueError, match="allowed.*constant.*dryden"):
        make_wind("hurricane", 1, 1)
    bad = [("constant", {"speed": -1.0}, "speed"), ("dryden", {"intensity": "extreme"}, "intensity"),
           ("dryden", {"W20": 0.0}, "W20"), ("shear", {"profile": "cubic"}, "profile"),
           ("shear", {"z0": 0.0, "profile": "log"}, "z0"), ("gust", {"gust_length": 0.0}, "gust_length"),
           ("gust", {"gust_start": (5.0, 1.0)}, "gust_start"), ("paper_turbulence", {"sigma_V": -1}, "sigma_V"),
           ("constant", {"direction": float("nan")}, "direction"),
           ("random", {"speed_range": (3.0, 1.0)}, "speed_range"), ("random", {"types": ("tornado",)}, "allowed"),
           ("dryden", {"intensity:moderate": None}, r"no parameter\(s\) 'intensity:moderate'; allowed: speed, direction, intensity"),
           ("random", {"typs": ["dryden"]}, r"'random' has no parameter\(s\) 'typs'; allowed: types")]
    for name, params, word in bad:
        with pytest.raises(ValueError, match=word):
            make_wind(name, 2, 2, **params)


def test_base_interface():
    m = make_wind("dryden", 2, 3, speed=torch.tensor([1.0, 4.0]))
    assert isinstance(m, WindModel) and m.speed.shape == (2,) and m.direction.shape == (2,)
    m.set_wind(speed=7.0, env_mask=torch.tensor([False, True]))
    assert torch.allclose(m.speed, torch.tensor([1.0, 7.0]))
    m64 = make_wind("dryden", 2, 3, dtype=torch.float64)
    p = flat_positions(2, 3).double()
    g = gen()
    m64.reset(ones(2), p, g)
    assert m64(p, torch.zeros(2, dtype=torch.float64), 0.5, g).dtype == torch.float64
