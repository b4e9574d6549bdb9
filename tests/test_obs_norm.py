"""Opt-in input standardisation of recurrent PPO (``train.obs_norm``): running per-feature statistics,
their update after the learning phase, and policy files that carry them."""

import pytest
import torch

import marl_vaa
from marl_vaa.algos.networks import ActorCritic, InputNorm, per_uav_dim
from marl_vaa.algos.policies import load_policy, save_policy
from marl_vaa.algos.ppo import PPOConfig, RecurrentPPO

FAST_ENV = dict(preset="realistic-8", info_oracle=False, sampler_params={"n_points": 256, "antipodal": True},
                reward="db", beam_substeps=1, max_cycles=8)


def _env(num_envs=2):
    return marl_vaa.SwarmVectorEnv(num_envs=num_envs, seed=0, **FAST_ENV)


def test_input_norm_merges_batches_into_the_mean_and_variance_of_all_rows():
    torch.manual_seed(0)
    norm = InputNorm(3)
    x = torch.randn(3, 7, 4, 3) * torch.tensor([0.1, 2.0, 5.0]) + torch.tensor([1.0, -3.0, 0.0])
    assert torch.equal(norm(x), x.clamp(-10, 10))  # starts as the identity
    for part in x:
        norm.update(part)
    rows = x.reshape(-1, 3)
    assert torch.allclose(norm.mean, rows.mean(0), atol=1e-5)
    assert torch.allclose(norm.var, rows.var(0, unbiased=False), rtol=1e-4)
    z = norm(x).reshape(-1, 3)
    assert torch.allclose(z.mean(0), torch.zeros(3), atol=1e-4) and torch.allclose(z.std(0, unbiased=False),
                                                                                 torch.ones(3), atol=1e-3)
    assert float(norm(torch.full((1, 3), 1e6)).max()) == norm.clip  # clipped to +-clip standard deviations


def test_default_network_has_no_input_statistics():
    env = _env()
    net = ActorCritic("mappo", env.n_agents, env.obs_dim, env.state_dim, 16)
    assert net.actor.norm is None and not any("norm" in k for k in net.state_dict())
    assert net.ctor_args()["obs_norm"] is False


def test_rollout_is_learnt_under_the_statistics_it_was_collected_with(tmp_path):
    """The statistics move only after the learning phase: with a vanishing step size the updated policy
    equals the rollout policy (KL ~ 0) although the statistics change after every update."""
    env = _env()
    cfg = PPOConfig(wiring="mappo", num_envs=2, rollout_steps=8, bptt_chunk=4, epochs=1, minibatches=1, lr=1e-12,
                    total_env_steps=64, hidden=16, obs_norm=True)
    ppo = RecurrentPPO(env, cfg, seed=0)
    means = []
    for _ in range(2):
        st = ppo.update()
        assert abs(st["loss/approx_kl"]) < 1e-6
        means.append(ppo.net.actor.norm.mean.clone())
    assert float(ppo.net.actor.norm.count) == 2 * 8 * 2 * env.n_agents  # updates x steps x envs x rows
    assert float(ppo.net.critic.norm.count) == 2 * 8 * 2
    assert not torch.equal(means[0], means[1])
    vel = [i for i, f in enumerate(env.core.feature_names()) if f == "vx"][0]
    assert 0.0 < float(ppo.net.actor.norm.var[vel]) < 1.0  # velocity estimates (m/s) are small inputs
    path = save_policy(ppo.net, tmp_path / "p.pt", meta={"obs_dim": env.obs_dim})
    pol = load_policy(path)
    assert pol.net.ctor_args()["obs_norm"] is True
    assert torch.equal(pol.net.actor.norm.mean, ppo.net.actor.norm.mean)
    obs, state, _ = env.reset(seed=3)
    from marl_vaa.algos.ppo import RecurrentPolicy

    ref = RecurrentPolicy(ppo.net)
    for p in (pol, ref):
        p.reset(2)
    assert torch.equal(pol.act(obs, state, env.core, torch.ones(2)), ref.act(obs, state, env.core, torch.ones(2)))


def test_obs_norm_must_be_a_boolean():
    with pytest.raises(ValueError, match="obs_norm must be true or false, got 'yes'"):
        PPOConfig(obs_norm="yes").validate()
