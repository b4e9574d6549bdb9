"""Beam timing (decision / interval / end), estimation noise, delay, velocity features and swarm sharing,
checked against theory: closed-form D at the same points, Gauss-Markov statistics, consensus rates."""

import math
import warnings

import pytest
import torch

import marl_vaa
from marl_vaa.config import load_env_config
from marl_vaa.core import SwarmCore
from marl_vaa.physics import directivity
from marl_vaa.physics.beam import hold_mean, sidelobe_points
from marl_vaa.physics.consensus import (average_consensus, comm_graph, is_connected, metropolis_weights,
                                        second_eigenvalue)
from marl_vaa.physics.noise import gauss_markov_step

FAST = dict(info_oracle=False, sampler_params={"n_points": 512, "antipodal": True}, dtype="float64")
TURB = dict(wind="dryden", wind_params={"intensity": "moderate"}, motion="hold")


def _core(n_envs=3, seed=0, **kw):
    core = SwarmCore(load_env_config("paper-8", **{**FAST, **kw}), n_envs=n_envs, seed=seed)
    core.reset(seed=seed)
    return core


def _closed_form_d(core, positions, weights):
    """D of ``weights`` at ``positions`` [B, N, 3] by physics.directivity (centroid phase centre)."""
    c, u0 = core.bs_direction(positions)
    return directivity(positions - c.unsqueeze(1), torch.polar(weights, core.phases), u0, core.config.wavelength)


def _rule(core):
    return torch.cos(core.phase_error_estimates()).clamp_min(0.0)


# ---------------------------------------------------------------------------- interval / end timing
@pytest.mark.parametrize("k", [1, 3, 5])
def test_interval_mean_is_trapezoid_of_closed_form_d_at_the_same_points(k):
    core = _core(beam_timing="interval", beam_substeps=k, **TURB)
    for _ in range(3):
        w = _rule(core)
        start = core.positions.clone()
        path = core.peek_hold_positions()
        assert path.shape == (3, k, 8, 3)
        d = torch.stack([_closed_form_d(core, start, w)] + [_closed_form_d(core, path[:, j], w) for j in range(k)], 1)
        expected = (d[:, 1:-1].sum(-1) + 0.5 * (d[:, 0] + d[:, -1])) / k
        core.step(w)
        torch.testing.assert_close(core.metrics.D_lin, expected, rtol=1e-9, atol=0)
        torch.testing.assert_close(core.metrics.D_decision_dB, 10 * torch.log10(d[:, 0]), rtol=1e-9, atol=0)
        torch.testing.assert_close(core.positions, path[:, -1], rtol=0, atol=0)


def test_interval_mean_converges_as_substeps_grow():
    """Drift under shear (deterministic, ~rad of phase per step): the hold mean converges with K."""
    def score(k):
        core = _core(n_envs=4, seed=3, wind="shear", motion="drift", beam_timing="interval", beam_substeps=k)
        w = core.init_weights.clone()
        out = []
        for _ in range(3):
            core.step(w)
            out.append(core.metrics.D_lin)
        return torch.stack(out)
    ref = score(128)
    errs = [float((score(k) - ref).abs().max()) for k in (1, 2, 4, 8, 16, 32)]
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-3 * float(ref.abs().max()), errs


def test_end_with_one_substep_equals_measuring_after_the_step():
    end = _core(seed=4, beam_timing="end", beam_substeps=1, **TURB)
    dec = _core(seed=4, **TURB)
    for _ in range(3):
        w = _rule(dec)
        end.step(w)
        dec.step(w)
        torch.testing.assert_close(end.positions, dec.positions, rtol=0, atol=0)
        after = dec.measure(dec.positions, w, dec.action_penalty(None))
        torch.testing.assert_close(end.metrics.D_lin, after.D_lin, rtol=1e-12, atol=0)
        torch.testing.assert_close(end.metrics.M_lin, after.M_lin, rtol=1e-12, atol=0)


def test_decision_timing_reports_the_same_values_twice():
    core = _core(**TURB)
    core.step(_rule(core))
    m = core.metrics
    assert torch.equal(m.D_decision_dB, m.D_dB) and torch.equal(m.M_decision_dB, m.M_dB)


@pytest.mark.parametrize("timing", ["decision", "interval", "end"])
def test_peek_does_not_advance_the_core(timing):
    kw = dict(beam_timing=timing, beam_substeps=4, position_noise=0.01, position_bias_sigma=0.01,
              velocity_noise=0.05, wind_speed_bias_sigma=0.3, **TURB)
    a, b = _core(seed=7, **kw), _core(seed=7, **kw)
    for _ in range(3):
        w = _rule(a)
        path = a.peek_hold_positions()
        a.peek_hold_positions()  # twice: still nothing consumed
        a.step(w)
        b.step(w)
        assert torch.equal(path[:, -1], a.positions)
        assert torch.equal(a.positions, b.positions)
        assert torch.equal(a.observe(), b.observe())
        assert torch.equal(a.metrics.D_lin, b.metrics.D_lin)


def test_score_hold_matches_the_step_score():
    core = _core(beam_timing="interval", beam_substeps=4, sidelobe_substeps=2, **TURB)
    w = _rule(core)
    d, m = core.score_hold(w, core.peek_hold_positions())
    core.step(w)
    torch.testing.assert_close(d, core.metrics.D_lin, rtol=1e-12, atol=0)
    torch.testing.assert_close(m, core.metrics.M_lin, rtol=1e-12, atol=0)


@pytest.mark.parametrize("timing", ["interval", "end"])
def test_decision_instant_after_a_hold_is_measured_as_from_scratch(timing):
    """The sidelobe terms kept from the end of a hold give the same decision-instant M as a fresh measurement."""
    core = _core(beam_timing=timing, beam_substeps=2, sidelobe_substeps=1, **TURB)
    for _ in range(3):
        w = _rule(core)
        fresh = core.measure(core.positions.clone(), w, core.action_penalty(None))
        core.step(w)
        torch.testing.assert_close(core.metrics.M_decision_dB, fresh.M_dB, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(core.metrics.D_decision_dB, fresh.D_dB, rtol=1e-12, atol=1e-12)


def test_sidelobe_points_and_hold_mean():
    assert sidelobe_points(6, 6) == [0, 1, 2, 3, 4, 5, 6]
    assert sidelobe_points(6, 2) == [0, 3, 6]
    assert sidelobe_points(6, 1) == [0, 6]
    with pytest.raises(ValueError, match="divide"):
        sidelobe_points(6, 4)
    x = torch.tensor([[1.0, 2.0, 3.0]])  # linear in time: the trapezoid mean is exact
    assert float(hold_mean(x)) == 2.0


# ---------------------------------------------------------------------------- noise, velocity, delay
def test_gauss_markov_variance_and_correlation_time():
    g = torch.Generator().manual_seed(0)
    sigma, tau, dt, n = 0.02, 5.0, 0.5, 20000
    b = sigma * torch.randn(n, generator=g, dtype=torch.float64)
    b0 = b.clone()
    lag = 10  # 5 s = one correlation time
    for _ in range(lag):
        b = gauss_markov_step(b, sigma, tau, dt, g)
    assert abs(float(b.std()) / sigma - 1) < 0.03
    rho = float((b0 * b).mean() / (b0.std() * b.std()))
    assert abs(rho - math.exp(-lag * dt / tau)) < 0.03


def test_position_bias_in_the_core_has_the_set_variance_and_correlation():
    core = _core(n_envs=200, seed=1, position_bias_sigma=0.02, position_bias_tau=2.0, max_cycles=50)
    b0 = core.position_bias.clone()
    for _ in range(4):  # 2 s = one correlation time
        core.step(core.init_weights)
    b = core.position_bias
    assert abs(float(b.std()) / 0.02 - 1) < 0.05
    rho = float((b0 * b).mean() / (b0.std() * b.std()))
    assert abs(rho - math.exp(-1.0)) < 0.05
    # the estimate is truth + bias when the white noise is off
    torch.testing.assert_close(core.position_estimates(), core.positions + b, rtol=0, atol=1e-12)


def test_velocity_feature_is_the_motion_velocity_without_noise():
    core = _core(observe_velocity=True, **TURB)
    core.step(_rule(core))
    obs = core.observe()
    names = core.feature_names()
    i = names.index("vx")
    torch.testing.assert_close(obs[..., i:i + 3], core.motion.velocity, rtol=0, atol=0)
    assert obs.shape[-1] == core.obs_dim == len(names)
    assert core.state().shape[-1] == core.state_dim


def test_observation_delay_shows_older_estimates():
    kw = dict(position_noise=0.01, **TURB)
    now, late = _core(seed=2, **kw), _core(seed=2, obs_delay_steps=2, **kw)
    seen = [now.observe()]
    for _ in range(4):
        w = now.init_weights
        now.step(w)
        late.step(w)
        seen.append(now.observe())
    cols = [0, 1, 2, 3, 5, 6]  # everything but the UAV's own current weight
    assert torch.equal(late.observe()[..., cols], seen[-3][..., cols])


# ---------------------------------------------------------------------------- consensus and sharing
def _graph(seed=0, n=10, rng=25.0):
    g = torch.Generator().manual_seed(seed)
    pos = torch.rand(4, n, 3, generator=g, dtype=torch.float64) * 50.0
    return pos, comm_graph(pos, rng)


def test_metropolis_weights_are_doubly_stochastic():
    _, adj = _graph()
    W = metropolis_weights(adj, torch.float64)
    torch.testing.assert_close(W, W.transpose(-1, -2))
    torch.testing.assert_close(W.sum(-1), torch.ones(4, 10, dtype=torch.float64))
    assert bool((W >= 0).all())


def test_consensus_converges_at_the_second_eigenvalue_rate():
    pos, adj = _graph(rng=40.0)
    assert bool(is_connected(adj).all())
    W = metropolis_weights(adj, torch.float64)
    lam = second_eigenvalue(W)
    assert bool((lam < 1).all())
    x0 = torch.randn(4, 10, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    exact = average_consensus(x0, None, None)
    err = lambda r: (average_consensus(x0, W, r) - exact).flatten(1).norm(dim=-1)
    e0 = err(0)
    for r in (5, 20, 60):
        assert bool((err(r) <= lam ** r * e0 * (1 + 1e-9) + 1e-12).all())
    for b in range(4):  # asymptotic per-round factor, where the error is still ~1e-4 of the start
        r = max(1, int(math.log(1e-4) / math.log(float(lam[b]))))
        rate = float(err(r + 1)[b] / err(r)[b])
        assert abs(rate - float(lam[b])) < 0.02 * float(lam[b]), (b, r, rate, float(lam[b]))
    torch.testing.assert_close(average_consensus(x0, W, 2000), exact, rtol=0, atol=1e-9)


def test_disconnected_graph_is_detected_and_warned():
    pos = torch.zeros(1, 4, 3, dtype=torch.float64)
    pos[0, 2:, 0] = 100.0  # two pairs 100 m apart
    adj = comm_graph(pos, 10.0)
    assert not bool(is_connected(adj)[0])
    core = _core(shared="phasor", consensus_rounds=3, comm_range=1e-3)
    with pytest.warns(RuntimeWarning, match="disconnected"):
        core.observe()


def test_exact_phasor_is_the_swarm_mean_in_every_row():
    core = _core(shared="phasor", position_noise=0.01, **TURB)
    core.step(_rule(core))
    ph = core.shared_phasor()
    d = core.phase_error_estimates()
    z = torch.complex(torch.cos(d), torch.sin(d)).mean(-1)
    torch.testing.assert_close(ph[..., 2], z.abs().unsqueeze(-1).expand(-1, 8))
    torch.testing.assert_close(ph[..., 0], (z.real / z.abs()).unsqueeze(-1).expand(-1, 8))
    names = core.feature_names()
    obs = core.observe()
    assert torch.equal(obs[..., names.index("cos_psi"):names.index("phasor_magnitude") + 1], ph)


def test_finite_rounds_phasor_approaches_the_exact_one():
    core = _core(shared="phasor", consensus_rounds=200, comm_range=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 30 m links connect a 50 m box of 8 UAVs here
        ph = core.shared_phasor()
    exact = _core(shared="phasor").shared_phasor()
    torch.testing.assert_close(ph, exact, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------- info keys and config
@pytest.mark.parametrize("timing", ["decision", "interval", "end"])
def test_info_keys_stable_across_reset_and_step(timing):
    v = marl_vaa.SwarmVectorEnv(num_envs=2, seed=0, preset="paper-8", max_cycles=2, beam_timing=timing, **FAST)
    *_, info = v.reset(seed=0)
    keys = set(info)
    for _ in range(3):
        *_, info = v.step(torch.full((2, 8), 0.5, dtype=torch.float64))
        assert set(info) == keys  # final_obs / final_state included: the same keys at reset and every step
    assert {"D_decision_dB", "M_decision_dB"} <= keys


@pytest.mark.parametrize("field,value,match", [
    ("beam_timing", "later", r"unknown beam_timing 'later'; allowed: decision, interval, end"),
    ("beam_substeps", 0, r"beam_substeps must be an integer >= 1"),
    ("beam_substeps", 2.5, r"beam_substeps must be an integer >= 1"),
    ("sidelobe_substeps", 3, r"sidelobe_substeps \(3\) must divide beam_substeps \(5\)"),
    ("sidelobe_substeps", 0, r"sidelobe_substeps must be null \(every beam sub-step\) or an integer >= 1"),
    ("obs_delay_steps", -1, r"obs_delay_steps must be an integer >= 0"),
    ("observe_velocity", "yes", r"observe_velocity must be true or false"),
    ("velocity_noise", -0.1, r"velocity_noise must be a finite number >= 0"),
    ("position_bias_sigma", float("nan"), r"position_bias_sigma must be a finite number >= 0"),
    ("position_bias_tau", 0.0, r"position_bias_tau must be a finite number > 0 seconds"),
    ("wind_speed_bias_sigma", -1.0, r"wind_speed_bias_sigma must be a finite number >= 0"),
    ("wind_direction_bias_sigma", "x", r"wind_direction_bias_sigma must be a finite number >= 0"),
    ("wind_bias_tau", -5.0, r"wind_bias_tau must be a finite number > 0 seconds"),
    ("shared", "gossip", r"unknown shared 'gossip'; allowed: centroid, phasor"),
    ("consensus_rounds", -2, r"consensus_rounds must be null \(the exact mean\) or an integer >= 0"),
    ("comm_range", 0.0, r"comm_range must be a number > 0 metres"),
])
def test_new_fields_bad_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        load_env_config("paper-8", **{field: value})


def test_old_config_without_new_fields_loads_unchanged(tmp_path):
    p = tmp_path / "old.yaml"
    p.write_text("preset: paper-8\nwind: dryden\nposition_noise: 0.01\n")
    cfg = load_env_config(path=p)
    assert (cfg.beam_timing, cfg.shared, cfg.obs_delay_steps, cfg.observe_velocity, cfg.consensus_rounds) == (
        "decision", "centroid", 0, False, None)
    assert (cfg.velocity_noise, cfg.position_bias_sigma, cfg.wind_speed_bias_sigma) == (0.0, 0.0, 0.0)
    core = SwarmCore(cfg, n_envs=1, seed=0)
    assert core.obs_dim == 10 and core.state_dim == 8 * 7 + 6


@pytest.mark.parametrize("name,n", [("realistic-8", 8), ("realistic-16", 16)])
def test_realistic_presets(name, n):
    cfg = load_env_config(name)
    assert (cfg.n_uavs, cfg.beam_timing, cfg.motion, cfg.shared) == (n, "interval", "hold", "centroid")
    assert cfg.position_noise > 0 and cfg.position_bias_sigma > 0 and cfg.observe_velocity
    paper = load_env_config(f"paper-{n}")
    assert (paper.beam_timing, paper.position_bias_sigma, paper.observe_velocity) == ("decision", 0.0, False)
