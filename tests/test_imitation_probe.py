"""The behaviour-cloning probe (train/imitation_probe.py): the rule's data, a fit that learns, the table."""

import math

import pytest
import torch

from marl_vaa.algos.networks import ActorCritic, per_uav_dim
from marl_vaa.config import load_env_config
from marl_vaa.envs.vector import SwarmVectorEnv
from train import imitation_probe as ip

torch.set_num_threads(1)


def _cfg():
    return load_env_config("realistic-8", reward="db", info_oracle=False, max_cycles=6,
                           sampler_params={"n_points": 256, "antipodal": True})


def test_rule_data_records_the_rules_weights_per_uav_episode():
    cfg = _cfg()
    x, s, w = ip.rule_data("phase_rule", cfg, envs=2, episodes=2)
    assert x.shape[:2] == (6, 2 * 2 * 8) and s.shape == w.shape == (6, 32)
    assert torch.equal(s[0], torch.ones(32)) and not s[1:].any()
    names = SwarmVectorEnv(cfg, num_envs=1, seed=0).core.feature_names()
    cos_delta = x[..., names.index("cos_delta")]
    assert torch.allclose(w, cos_delta.clamp_min(0.0), atol=1e-5)  # phase_rule: max(0, cos delta_hat)


def test_clone_fits_a_memoryless_rule():
    cfg = _cfg()
    x, s, w = ip.rule_data("phase_rule", cfg, envs=4, episodes=2)
    env = SwarmVectorEnv(cfg, num_envs=1, seed=0)
    torch.manual_seed(0)
    net = ActorCritic("mappo", 8, env.obs_dim, env.state_dim, 32, per_uav_dim=per_uav_dim(env.core.feature_names()))
    curve = ip.clone(net, x, s, w, iters=300, batch=32, lr=3e-3, log=lambda m: None)
    assert len(curve) == 10 and all(math.isfinite(c) for c in curve)
    assert curve[-1] < 0.25 * float(w.var()) < curve[0]


def test_probe_table_and_cli_errors(tmp_path, capsys):
    res = ip.probe("realistic-8", ["phase_rule"], None, envs=2, data_episodes=1, iters=3, batch=4, lr=3e-3,
                   episodes=1, hidden=8, eval_curve=True, log=lambda m: None)
    assert res["hidden"] == 8 and [it for it, _ in res["rules"]["phase_rule"]["D_curve"]] == [1, 2, 3]
    assert "during the fit" in ip.markdown(res, "cmd")
    r = res["rules"]["phase_rule"]
    assert set(r) >= {"rule", "clone", "mse_curve", "weight_var"} and math.isfinite(r["clone"]["D_dB"])
    assert "| phase_rule |" in ip.markdown(res, "cmd") and "memory: its LSTM" in ip.markdown(res, "cmd")
    win = ip.probe("realistic-8", ["phase_rule"], None, envs=1, data_episodes=1, iters=2, batch=4, lr=3e-3,
                   episodes=1, hidden=8, window=3, obs_norm=True, log=lambda m: None)
    assert "memory: a window of its last 3 inputs) with standardised inputs" in ip.markdown(win, "cmd")
    for argv, msg in ((["--rules", "nope"], "allowed: phase_rule"), (["--iters", "0"], "--iters must be >= 1"),
                      (["--hidden", "0"], "--hidden must be >= 1"), (["--window", "1"], "--window must be 0"),
                      (["--action-margin", "0.7"], "--action-margin must be a number in [0, 0.5]"),
                      (["--set", "env.motion=nope"], "--set: unknown motion 'nope'; allowed: drift, hold, mixed")):
        with pytest.raises(SystemExit):
            ip.main(argv)
        assert msg in capsys.readouterr().err


def test_config_overrides_reach_the_rules_scenario():
    """--set changes the env the rule is rolled out and scored in (here: drift in shear with the filter's columns)."""
    sets = ("env.motion=drift", "env.wind=shear", "env.wind_params={}", "env.observe_filter=true",
            "env.displacement_frame=swarm")  # the clone is scored in the frame its data were recorded in
    res = ip.probe("realistic-8", ["phase_rule"], None, envs=1, data_episodes=1, iters=2, batch=2, lr=3e-3,
                   episodes=1, hidden=8, sets=sets, eval_curve=True, log=lambda m: None)
    hold = ip.probe("realistic-8", ["phase_rule"], None, envs=1, data_episodes=1, iters=1, batch=2, lr=3e-3,
                    episodes=1, hidden=8, log=lambda m: None)
    assert res["sets"] == list(sets)
    assert res["rules"]["phase_rule"]["rule"]["D_dB"] != hold["rules"]["phase_rule"]["rule"]["D_dB"]
