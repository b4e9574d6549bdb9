"""Hand-made rules and clairvoyant references: interface, theory and the orderings that must hold."""

import math

import pytest
import torch

from marl_vaa.algos.policies import POLICY_NAMES, make_policy
from marl_vaa.algos.references import ClairvoyantPolicy, consensus_ceiling_weights, hold_phase_errors, scoring_path
from marl_vaa.algos.rules import KalmanRulePolicy, consensus_weights, expected_cos_weights
from marl_vaa.config import load_env_config
from marl_vaa.core import SwarmCore

NEW = ("consensus_rule", "velocity_rule", "kalman_rule", "kalman_consensus_rule", "clairvoyant_local",
       "clairvoyant_consensus", "clairvoyant")
QUIET = dict(position_noise=0.0, position_bias_sigma=0.0, velocity_noise=0.0, wind_speed_noise=0.0,
             wind_direction_noise=0.0, wind_speed_bias_sigma=0.0, wind_direction_bias_sigma=0.0)
SHEAR_DRIFT = dict(wind="shear", wind_params={"profile": "linear"}, motion="drift")


def _core(preset="realistic-8", B=4, seed=0, **kw):
    cfg = load_env_config(preset, **{"shared": "phasor", "info_oracle": False, **kw})
    core = SwarmCore(cfg, B, seed=seed)
    core.reset()
    return core


def _run(core, names, steps, fn):
    """Step the core ``steps`` times with the first policy's weights; call fn(t, path, weights dict) each step."""
    pols = {n: make_policy(n) for n in names}
    for p in pols.values():
        p.reset(core.B, device=core.device)
    starts = torch.ones(core.B)
    for t in range(steps):
        obs = core.observe()
        ws = {n: p.act(obs, None, core, starts) for n, p in pols.items()}
        path = core.positions.unsqueeze(1) if core.config.beam_timing == "decision" else core.peek_hold_positions()
        fn(t, path, ws)
        core.step(ws[names[0]])
        starts = torch.zeros(core.B)


@pytest.mark.parametrize("preset,extra", [("realistic-8", {}), ("paper-8", {}),
                                          ("realistic-8", {"obs_delay_steps": 1, "consensus_rounds": 2})])
def test_every_policy_returns_weights_in_unit_box_on_the_core_device(preset, extra):
    core = _core(preset, B=3, **extra)

    def check(t, path, ws):
        for name, w in ws.items():
            assert w.shape == (3, core.N), name
            assert w.device == core.device and w.dtype == core.dtype, name
            assert bool(torch.isfinite(w).all()) and float(w.min()) >= 0.0 and float(w.max()) <= 1.0, name

    _run(core, ["phase_rule", *NEW], 3, check)


def test_names_are_registered_and_parameters_checked():
    from marl_vaa.experiments.spec import FIXED_POLICIES
    from marl_vaa.evaluate import resolve_policy

    for n in NEW:
        assert make_policy(n).name == n and resolve_policy(n).name == n
        assert n in FIXED_POLICIES
    core = SwarmCore(load_env_config("realistic-8", shared="centroid", info_oracle=False), 2, seed=0)
    core.reset()
    for n in ("consensus_rule", "kalman_consensus_rule"):
        pol = make_policy(n)
        pol.reset(2)
        with pytest.warns(RuntimeWarning, match="shared: phasor"):
            pol.act(core.observe(), None, core, torch.ones(2))
    with pytest.raises(ValueError, match="q must be"):
        KalmanRulePolicy(q=-1.0)
    with pytest.raises(ValueError, match="iters must be"):
        ClairvoyantPolicy(iters=-3)


def test_pure_rule_functions():
    delta = torch.tensor([[0.0, math.pi / 3, math.pi]])
    assert consensus_weights(delta, torch.tensor([math.pi / 3])).tolist()[0] == pytest.approx([0.5, 1.0, 0.0], abs=1e-6)
    mu = torch.zeros(1, 2, 3)
    var = torch.tensor([[[0.0, 2.0, 0.5], [0.0, 2.0, 0.5]]])
    # E[cos] of N(0, s^2) is exp(-s^2 / 2)
    assert expected_cos_weights(mu, var)[0].tolist() == pytest.approx([1.0, math.exp(-1.0), math.exp(-0.25)])


def test_consensus_rule_with_exact_mean_is_near_the_oracle_at_the_decision_instant():
    # 100 random swarms: paper-8 geometry, phases scrambled by 10 s of moderate turbulence in hold
    core = _core("paper-8", B=100, seed=3, wind="dryden", wind_params={"intensity": "moderate"}, motion="hold",
                 consensus_rounds=None, **QUIET)
    for _ in range(20):
        core.step(torch.ones(100, core.N))
    w = make_policy("consensus_rule").act(core.observe(), None, core, torch.zeros(100))
    d_rule = 10 * torch.log10(core.instant_beam(w).D_lin)
    d_oracle = 10 * torch.log10(core.instant_beam(core.oracle_weights()).D_lin)
    d_local = 10 * torch.log10(core.instant_beam(make_policy("phase_rule").act(core.observe(), None, core, None)).D_lin)
    gap = float((d_oracle - d_rule).mean())
    assert 0.0 <= gap < 0.7
    assert float(d_rule.mean()) > float(d_local.mean())  # the shared phase is worth something


def test_prediction_is_exact_under_linear_shear_drift_without_noise():
    # drift in a linear shear: every UAV flies at a constant velocity, which the constant-velocity model
    # predicts exactly; velocity_rule then equals the phase rule on the true phase at mid-hold (t + 0.25 s)
    # and kalman_rule the clairvoyant local ceiling
    core = _core(B=4, **SHEAR_DRIFT, **QUIET)

    def check(t, path, ws):
        if t < 3:  # the shared centre's velocity needs two decisions
            return
        full = scoring_path(core)  # t, t + 0.1, ..., t + 0.5 s
        assert torch.allclose(full[:, 1:], path)
        mid = 0.5 * (full[:, 2] + full[:, 3])  # t + 0.25 s (exact: constant velocities)
        delta = hold_phase_errors(mid.unsqueeze(1), core.phases, core.bs, core.config.wavelength)[:, 0]
        assert torch.allclose(ws["velocity_rule"], torch.cos(delta).clamp_min(0), atol=0.05)
        assert torch.allclose(ws["kalman_rule"], ws["clairvoyant_local"], atol=0.05)

    _run(core, ["velocity_rule", "kalman_rule", "clairvoyant_local"], 6, check)


def test_reference_orderings_hold():
    core = _core(B=8, seed=1, **QUIET)
    names = ["phase_rule", "oracle", "clairvoyant_local", "clairvoyant_consensus", "clairvoyant"]
    d = {n: [] for n in names}

    def score(t, path, ws):
        for n in names:
            d[n].append(core.score_hold(ws[n], path)[0])
        # by construction: the optimiser keeps the best of its starts, per env and step
        for n in ("oracle", "clairvoyant_local", "clairvoyant_consensus"):
            assert bool((d["clairvoyant"][-1] >= d[n][-1] * (1 - 1e-5)).all()), n

    _run(core, names, 8, score)
    mean = {n: float(10 * torch.log10(torch.stack(v)).mean()) for n, v in d.items()}
    assert mean["clairvoyant"] >= mean["clairvoyant_consensus"] >= mean["clairvoyant_local"] >= mean["phase_rule"]


def test_consensus_ceiling_rotation_is_the_interval_mean_phase():
    delta = torch.tensor([[[0.1, 0.3, 2.0], [0.2, 0.4, 2.2], [0.5, 0.1, 1.0]]])  # [B=1, K=3, N=3]
    a = torch.tensor([0.25, 0.5, 0.25])  # the trapezoid weights of three points
    z = (a[:, None] * torch.exp(1j * delta[0])).sum()
    expect = (a[:, None] * torch.cos(delta[0] - torch.angle(z))).sum(0).clamp_min(0)
    assert torch.allclose(consensus_ceiling_weights(delta, a)[0], expect, atol=1e-6)
    assert torch.allclose(consensus_ceiling_weights(delta), consensus_ceiling_weights(delta, torch.ones(3) / 3))


def test_kalman_rule_beats_phase_rule_under_interval_timing_with_noise():
    # receiver-like white position and velocity noise (realistic-8 without the bias); paired over the same holds
    core = _core(B=12, seed=2, position_bias_sigma=0.0)
    d = {"phase_rule": [], "kalman_rule": []}

    def score(t, path, ws):
        for n in d:
            d[n].append(10 * torch.log10(core.score_hold(ws[n], path)[0]))

    _run(core, list(d), 30, score)
    gain = torch.stack(d["kalman_rule"][3:]) - torch.stack(d["phase_rule"][3:])
    assert float(gain.mean()) > 0.2
