"""The model-based learner ``beamgrad``: config, the gradient it follows, learning, exact resume, policy files."""

import copy

import pytest
import torch

from marl_vaa.algos.beam_gradient import BeamGradConfig, BeamGradient
from marl_vaa.algos.policies import load_policy
from marl_vaa.envs.vector import SwarmVectorEnv
from marl_vaa.evaluate import evaluate_policy
from marl_vaa.runio import torch_load
from marl_vaa.train import load_train_config, train_recurrent
from conftest import TINY_TRAIN

torch.set_num_threads(1)

TINY = {**copy.deepcopy(TINY_TRAIN), "algo": "beamgrad",
        "train": {"num_envs": 2, "rollout_steps": 10, "bptt_chunk": 5, "total_env_steps": 80, "max_wall_time_s": 600,
                  "oracle_every": 5, "hidden": 16}}


def _cfg(tmp_path, name, **over):
    return load_train_config(data={**copy.deepcopy(TINY), "run_dir": str(tmp_path / name), **over})


def test_config_errors_name_the_key_and_what_is_allowed():
    with pytest.raises(ValueError, match=r"unknown beamgrad hyperparameter\(s\) \['epochs'\]; allowed: .*bptt_chunk"):
        load_train_config(data={**TINY, "train": {"epochs": 3}})
    with pytest.raises(ValueError, match=r"rollout_steps \(10\) must be a multiple of bptt_chunk \(3\)"):
        load_train_config(data=TINY, sets=["train.bptt_chunk=3"])
    with pytest.raises(ValueError, match="unknown lr_schedule 'kl_adaptive'; allowed: constant, linear"):
        BeamGradConfig(lr_schedule="kl_adaptive").validate()
    with pytest.raises(ValueError, match="window must be 0 .* or an integer >= 2"):
        BeamGradConfig(window=1).validate()
    assert "wiring" not in BeamGradConfig.keys() and "lr" in BeamGradConfig.keys()


def test_window_and_action_margin_reach_the_policy_file(tmp_path):
    cfg = _cfg(tmp_path, "run", train={**TINY["train"], "window": 3, "action_margin": 0.1})
    train_recurrent(cfg, tmp_path / "run", progress=False)
    pol = load_policy(tmp_path / "run" / "policy.pt")
    assert pol.net.actor.window == 3 and pol.net.ctor_args()["window"] == 3 and pol.net.action_margin == 0.1


@pytest.mark.parametrize("preset", ["paper-8", "realistic-8"])
def test_the_loss_is_the_reward_the_step_then_pays(preset):
    """The model reward of the weights (scored on the peeked hold) equals the reward the env step returns."""
    tc = load_train_config(data={**TINY, "env": {"preset": preset, "reward": "db", "info_oracle": False,
                                                 "sampler_params": {"n_points": 256, "antipodal": True}}})
    env = SwarmVectorEnv(tc.env_config(), num_envs=3, seed=1)
    tr = BeamGradient(env, tc.ppo_config(), seed=1)
    from marl_vaa.core import beam_reward

    for _ in range(3):
        w = tr.weights()
        path = None if env.core.config.beam_timing == "decision" else env.core.peek_hold_positions()
        d, m = env.core.score_hold(w, path)
        r = beam_reward(env.core.config, d, m)
        grad = torch.autograd.grad(r.sum(), list(tr.net.actor.parameters()), allow_unused=True)
        assert any(g is not None and g.abs().sum() > 0 for g in grad)  # the beam model's gradient reaches the actor
        tr.actor_hc = tuple(h.detach() for h in tr.actor_hc)
        tr.obs, tr.state, reward, *_ = env.step(w.detach())
        torch.testing.assert_close(r.detach(), reward, rtol=1e-4, atol=1e-4)


def test_it_learns_the_one_shot_problem(tmp_path):
    """On paper-8 (decision timing, exact estimates) a few hundred gradient steps lift D well above the static
    weights' D (measured 0.0 dB at the start and ~4.5 dB above it after 80 updates)."""
    tc = load_train_config(data={**TINY, "env": {"preset": "paper-8", "reward": "db", "info_oracle": False,
                                                 "wind": "dryden", "motion": "hold",
                                                 "sampler_params": {"n_points": 256, "antipodal": True}}},
                           sets=["train.num_envs=8", "train.lr=0.03", "train.total_env_steps=16000"])
    env = SwarmVectorEnv(tc.env_config(), num_envs=8, seed=0)
    tr = BeamGradient(env, tc.ppo_config(), seed=0)
    gain = []
    for _ in range(80):
        st = tr.update()
        gain.append(st["D_dB"] - st["static_D_dB"])
    first, last = sum(gain[:5]) / 5, sum(gain[-10:]) / 10
    assert abs(first) < 1.0 and last > first + 2.0, (first, last)


def test_resume_matches_the_uninterrupted_run_and_the_policy_evaluates(tmp_path):
    full = _cfg(tmp_path, "full")
    train_recurrent(full, tmp_path / "full", progress=False)
    part = _cfg(tmp_path, "part")
    (tmp_path / "part").mkdir()
    train_recurrent(part, tmp_path / "part", progress=False, stop_after_updates=2)
    train_recurrent(part, tmp_path / "part", resume=True, progress=False)
    a = torch_load(tmp_path / "full" / "checkpoints" / "latest.pt")["trainer"]["net"]
    b = torch_load(tmp_path / "part" / "checkpoints" / "latest.pt")["trainer"]["net"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    header = (tmp_path / "full" / "progress.csv").read_text().splitlines()[0]
    assert "model_reward" in header and "grad_norm" in header
    pol = load_policy(tmp_path / "full" / "policy.pt")
    assert pol.meta["algo"] == "beamgrad" and pol.meta["finished"] and pol.decentralised
    out = evaluate_policy(pol, env_config=full.env_config(), episodes=1, refined_episodes=0, keep_steps=False)
    assert torch.isfinite(torch.tensor(out["summary"]["D_dB"]))


def test_the_shipped_configs_load():
    for preset in ("paper-8", "paper-16", "realistic-8", "realistic-16"):
        tc = load_train_config(f"configs/beamgrad-{preset}.yaml")
        assert tc.algo == "beamgrad" and tc.ppo_config().lr == 0.01
