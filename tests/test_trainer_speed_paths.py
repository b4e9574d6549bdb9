"""The trainer's fast paths give the numbers of the plain ones: unvalidated Beta, chunk-start hidden
states, foreach optimiser steps; divergence is still reported in one line."""

import math

import pytest
import torch

import marl_vaa
from marl_vaa.algos.networks import beta_dist
from marl_vaa.algos.ppo import PPOConfig, RecurrentPPO

torch.set_num_threads(1)

FAST_ENV = dict(preset="paper-8", wind="dryden", wind_params={"intensity": "moderate"}, motion="hold",
                info_oracle=False, sampler_params={"n_points": 256, "antipodal": True}, reward="db")


def _ppo(wiring="mappo", **kw):
    env = marl_vaa.SwarmVectorEnv(num_envs=2, seed=0, max_cycles=8, **FAST_ENV)
    cfg = PPOConfig(wiring=wiring, num_envs=2, rollout_steps=10, bptt_chunk=5, epochs=2, total_env_steps=60, **kw)
    return RecurrentPPO(env, cfg, seed=0)


def test_unvalidated_beta_gives_the_same_samples_log_probs_and_entropy():
    out = torch.randn(4, 3, 6)
    checked, fast = beta_dist(out), beta_dist(out, validate=False)
    torch.manual_seed(1)
    a = checked.sample()
    torch.manual_seed(1)
    b = fast.sample()
    assert torch.equal(a, b)
    assert torch.equal(checked.log_prob(a), fast.log_prob(a))
    assert torch.equal(checked.entropy(), fast.entropy())
    with pytest.raises(ValueError):  # the validated one still rejects bad parameters
        beta_dist(torch.full((2, 2), float("nan")))


@pytest.mark.parametrize("wiring,extra", [("mappo", {}), ("ppo_la", {}), ("ppo_la", {"actor": "shared"})])
def test_chunk_start_states_replay_the_rollout_policy(wiring, extra):
    # learning restarts every BPTT chunk from the stored hidden state: before any step, the actor over
    # the chunks must give back the rollout's own log-probabilities (ratio 1)
    ppo = _ppo(wiring, **extra)
    ppo.update()  # hidden states are non-zero from here on
    s, _ = ppo.rollout()
    net, cfg = ppo.net, ppo.cfg
    T, B = s["dones"].shape
    L, R, A = cfg.bptt_chunk, net.rows, net.act_dim
    K = T // L
    assert s["actor_h"].shape == (K, 1, B * R, net.actor.state_size)
    assert s["critic_c"].shape == (K, 1, B * net.critic_rows, net.critic.state_size)
    assert s["actor_h"].abs().sum() > 0
    with torch.no_grad():
        for k in range(K):
            x = s["actor_in"][k * L:(k + 1) * L].reshape(L, B * R, -1)
            starts = s["starts"][k * L:(k + 1) * L].repeat_interleave(R, dim=1)
            out, _ = net.actor(x, (s["actor_h"][k], s["actor_c"][k]), starts)
            logp = beta_dist(out.view(L, B, R, 2 * A)).log_prob(s["actions"][k * L:(k + 1) * L]).sum(-1)
            assert torch.allclose(logp, s["logp"][k * L:(k + 1) * L], atol=1e-4)


def test_seeded_updates_repeat_exactly():
    a = _ppo("ppo_la", lr_schedule="kl_adaptive")  # the trainer draws from torch's global generator
    sa = [a.update() for _ in range(2)]
    b = _ppo("ppo_la", lr_schedule="kl_adaptive")
    sb = [b.update() for _ in range(2)]
    assert [sorted(d) for d in sa] == [sorted(d) for d in sb]
    assert all(math.isnan(x[k]) and math.isnan(y[k]) or x[k] == y[k] for x, y in zip(sa, sb) for k in x)
    assert all(torch.equal(p, q) for p, q in zip(a.net.parameters(), b.net.parameters()))


def test_diverged_policy_is_one_clear_error():
    ppo = _ppo()
    with torch.no_grad():
        ppo.net.actor.head.bias.fill_(float("nan"))
    with pytest.raises(ValueError, match="not finite"):
        ppo.update()


def test_fused_beta_terms_match_torch_distributions_and_their_gradients():
    from marl_vaa.algos.networks import beta_log_prob, beta_log_prob_entropy, beta_params, beta_std

    torch.manual_seed(0)
    out = torch.randn(5, 4, 6, dtype=torch.float64, requires_grad=True)
    x = torch.rand(5, 4, 3, dtype=torch.float64).clamp(1e-6, 1 - 1e-6)
    ref = beta_dist(out)
    logp, ent = beta_log_prob_entropy(*beta_params(out), x)
    assert torch.allclose(logp, ref.log_prob(x), atol=1e-10) and torch.allclose(ent, ref.entropy(), atol=1e-10)
    assert torch.equal(beta_log_prob(*beta_params(out), x), logp)
    assert torch.allclose(beta_std(*beta_params(out)), ref.variance.sqrt())
    g_ref = torch.autograd.grad((ref.log_prob(x) * 0.3 + ref.entropy() * 0.7).sum(), out)[0]
    g_new = torch.autograd.grad((logp * 0.3 + ent * 0.7).sum(), out)[0]
    assert torch.allclose(g_new, g_ref, atol=1e-9)
    a = (1.5 + torch.rand(3, 2, dtype=torch.float64)).requires_grad_()
    b = (1.5 + torch.rand(3, 2, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(lambda a, b: beta_log_prob_entropy(a, b, x[0, :3, :2]), (a, b))
