"""Recurrent PPO: GAE, hidden-state resets, decentralised execution, truncation bootstrap, resume."""

import copy

import pytest
import torch

import marl_vaa
from marl_vaa.algos.ppo import ActorCritic, PPOConfig, RecurrentPPO, RecurrentNet, compute_gae, schedule_value

torch.set_num_threads(1)

FAST_ENV = dict(preset="paper-8", wind="dryden", wind_params={"intensity": "moderate"}, motion="hold",
                info_oracle=False, sampler_params={"n_points": 256, "antipodal": True}, reward="db")


def test_gae_hand_computed_with_termination_and_truncation():
    # 2 envs, 3 steps. env 0: episode ends (terminated) at t=1; env 1: truncation at t=2 whose
    # bootstrap gamma * V(final) is already folded into its reward.
    g, lam = 0.9, 0.8
    rewards = torch.tensor([[1.0, 0.5], [2.0, 0.0], [0.5, 1.0 + 0.9 * 4.0]])
    values = torch.tensor([[0.5, 1.0], [1.0, 2.0], [2.0, 3.0]])
    dones = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    next_value = torch.tensor([3.0, 10.0])
    adv, ret = compute_gae(rewards, values, dones, next_value, g, lam)
    # env 0 by hand
    d2 = 0.5 + g * 3.0 - 2.0
    a2 = d2
    d1 = 2.0 - 1.0  # terminal: no bootstrap
    a1 = d1
    d0 = 1.0 + g * 1.0 - 0.5
    a0 = d0 + g * lam * a1
    # env 1 by hand: the value 10.0 after the truncated step must not leak in
    e2 = (1.0 + 0.9 * 4.0) - 3.0
    e1 = 0.0 + g * 3.0 - 2.0 + g * lam * e2
    e0 = 0.5 + g * 2.0 - 1.0 + g * lam * e1
    expected = torch.tensor([[a0, e0], [a1, e1], [a2, e2]])
    assert torch.allclose(adv, expected, atol=1e-6)
    assert torch.allclose(ret, adv + values)


def test_hidden_state_reset_at_episode_start():
    torch.manual_seed(0)
    net = RecurrentNet(5, 2, 16, head_std=1.0)
    x = torch.randn(4, 3, 5)
    hc = (torch.randn(1, 3, 16), torch.randn(1, 3, 16))
    starts = torch.zeros(4, 3)
    starts[2, 1] = 1.0  # env 1 starts a new episode at step 2
    out, _ = net(x, hc, starts)
    fresh, _ = net(x[2:, 1:2], net.initial_state(1, "cpu"), torch.zeros(2, 1))
    assert torch.allclose(out[2:, 1], fresh[:, 0], atol=1e-6)  # history before the start is forgotten
    carried, _ = net(x[2:, 1:2], (hc[0][:, 1:2], hc[1][:, 1:2]), torch.zeros(2, 1))
    assert not torch.allclose(out[2:, 1], carried[:, 0], atol=1e-4)
    full, _ = net(x, hc, torch.zeros(4, 3))  # without starts, the other envs are unaffected
    assert torch.allclose(out[:, 0], full[:, 0]) and torch.allclose(out[:, 2], full[:, 2])


def test_window_memory_reads_the_last_k_inputs_of_the_episode():
    torch.manual_seed(0)
    K, D = 4, 3
    net = RecurrentNet(D, 2, 16, head_std=1.0, window=K)
    assert not net.recurrent and net.state_size == (K - 1) * D
    x = torch.randn(7, 2, D)
    starts = torch.zeros(7, 2)
    starts[0] = 1.0
    starts[4, 1] = 1.0  # row 1 starts a new episode at step 4
    whole, _ = net(x, net.initial_state(2, "cpu"), starts)
    # the window by hand: step t reads steps t-K+1 .. t of its episode, zeros before the episode's start
    for t in range(7):
        for m, start in ((0, 0), (1, 4 if t >= 4 else 0)):
            rows = [x[s, m] if s >= start else torch.zeros(D) for s in range(t - K + 1, t + 1)]
            ref = net.head(net.mlp(net.encoder(torch.cat(rows))))
            assert torch.allclose(whole[t, m], ref, atol=1e-6)
    # stepping one at a time with the carried state gives the same outputs (rollout = learning)
    hc, steps = net.initial_state(2, "cpu"), []
    for t in range(7):
        out, hc = net(x[t : t + 1], hc, starts[t : t + 1])
        steps.append(out[0])
    assert torch.allclose(torch.stack(steps), whole, atol=1e-6)
    # a chunk started from the state carried to its start gives the same outputs
    _, hc3 = net(x[:3], net.initial_state(2, "cpu"), starts[:3])
    rest, _ = net(x[3:], hc3, starts[3:])
    assert torch.allclose(rest, whole[3:], atol=1e-6)
    with pytest.raises(ValueError, match="window must be 0"):
        RecurrentNet(D, 2, 16, head_std=1.0, window=1)


def test_action_margin_reaches_exact_zero_and_one_weights():
    net = ActorCritic("mappo", 4, 6, 30, 8, action_margin=0.25)
    a = torch.tensor([[[0.05], [0.2], [0.5], [0.95]]])  # [B=1, R=4, A=1]
    assert torch.allclose(net.to_weights(a), torch.tensor([[0.0, 0.05, 0.5, 1.0]]))
    plain = ActorCritic("mappo", 4, 6, 30, 8)
    assert torch.equal(plain.to_weights(a), a.reshape(1, 4))  # no margin: the weight is the action
    with pytest.raises(ValueError, match=r"action_margin must be a number in \[0, 0.5\]"):
        PPOConfig(action_margin=0.7).validate()


def test_mappo_execution_is_decentralised():
    torch.manual_seed(0)
    B, N, D, S = 3, 8, 10, 60
    net = ActorCritic("mappo", N, D, S, 32)
    for p in net.parameters():  # non-trivial weights
        p.data.normal_(0, 0.5)
    obs = torch.randn(B, N, D)
    state = torch.randn(B, S)
    T = 3
    seq = torch.randn(T, B, N, D)

    def dists(o_seq):
        hc = net.actor.initial_state(B * N, "cpu")
        out, _ = net.actor(o_seq.reshape(T, B * N, D), hc, torch.zeros(T, B * N))
        return out.reshape(T, B, N, -1)

    base = dists(seq)
    for j in range(N):
        changed = seq.clone()
        changed[:, :, j] += torch.randn(T, B, D) * 3.0
        out = dists(changed)
        others = [i for i in range(N) if i != j]
        assert torch.equal(out[:, :, others], base[:, :, others])  # UAV i's distribution unchanged
        assert not torch.allclose(out[:, :, j], base[:, :, j])
    # the global state is not an input of the actor at all
    assert torch.equal(net.actor_input(obs, state), obs)


def _ppo(wiring, **kw):
    env = marl_vaa.SwarmVectorEnv(num_envs=2, seed=0, max_cycles=8, **FAST_ENV)
    cfg = PPOConfig(wiring=wiring, num_envs=2, rollout_steps=10, bptt_chunk=5, epochs=2, total_env_steps=60, **kw)
    return RecurrentPPO(env, cfg, seed=0)


@pytest.mark.parametrize("wiring", ["mappo", "ppo_la"])
def test_smoke_updates_change_parameters(wiring):
    ppo = _ppo(wiring)
    before = copy.deepcopy(ppo.net.state_dict())
    for _ in range(2):
        st = ppo.update()
    assert ppo.global_step == 40
    assert all(torch.isfinite(torch.tensor(v)) for k, v in st.items() if k.startswith("loss/"))
    assert any(not torch.equal(before[k], v) for k, v in ppo.net.state_dict().items())
    assert "episodic_return" in st  # max_cycles=8 < 20 steps: episodes finished


def test_truncation_bootstraps_from_final_state_value():
    ppo = _ppo("mappo", gamma=0.9)
    raw = []
    orig = ppo.env.step

    def recording_step(a):
        out = orig(a)
        raw.append((out[2].clone(), out[4].clone(), out[5].get("final_state")))
        return out

    ppo.env.step = recording_step
    s, _ = ppo.rollout()
    t_trunc = [t for t, (_, tr, _) in enumerate(raw) if bool(tr.any())]
    assert t_trunc == [7]
    env_r = torch.stack([r for r, _, _ in raw])
    others = [t for t in range(10) if t != 7]
    assert s["rewards"].shape == (10, 2, 1)  # [T, B, critic rows]
    assert torch.allclose(s["rewards"][others, :, 0], env_r[others].float())
    bonus = s["rewards"][7, :, 0] - env_r[7].float()
    assert torch.all(bonus.abs() > 0)  # gamma * V(final) added at the truncation step
    assert torch.equal(s["dones"][7], torch.ones(2))
    assert torch.equal(s["starts"][8], torch.ones(2))  # the reset flag reaches the next step


def test_ppo_config_errors_are_clear():
    with pytest.raises(ValueError, match="wiring"):
        PPOConfig(wiring="qmix").validate()
    with pytest.raises(ValueError, match="gamma must be in"):
        PPOConfig(gamma=1.5).validate()
    with pytest.raises(ValueError, match="lr must be"):
        PPOConfig(lr=-1.0).validate()
    with pytest.raises(ValueError, match="multiple of bptt_chunk"):
        PPOConfig(rollout_steps=25, bptt_chunk=10).validate()
    with pytest.raises(ValueError, match="lr_schedule"):
        PPOConfig(lr_schedule="cosine").validate()


@pytest.mark.parametrize("schedule", ["linear", "kl_adaptive"])
def test_lr_schedules_move_the_step_size(schedule):
    ppo = _ppo("mappo", lr_schedule=schedule, target_kl=1e-6 if schedule == "kl_adaptive" else 0.02)
    ppo.update()
    ppo.update()
    assert ppo.lr < ppo.cfg.lr
    assert ppo.opt.param_groups[0]["lr"] == pytest.approx(ppo.lr)


def test_sidelobe_weight_schedule_values_and_errors():
    pts = [[100, 1.0], [300, 0.0]]
    assert [schedule_value(pts, x) for x in (0, 100, 200, 300, 10**6)] == [1.0, 1.0, 0.5, 0.0, 0.0]
    assert schedule_value([[0, 0.25]], 5) == 0.25
    PPOConfig(sidelobe_weight_schedule=pts).validate()
    for bad in ([], [[100, 1.0], [100, 0.0]], [[10, -1.0]], [[1.5, 1.0]], [[10]], "0:1", [[True, 1.0]],
                [[0, float("nan")]]):
        with pytest.raises(ValueError, match="sidelobe_weight_schedule must be a non-empty list"):
            PPOConfig(sidelobe_weight_schedule=bad).validate()


def test_sidelobe_weight_schedule_sets_the_training_reward():
    # db reward with w = 0 from the start: the env's reward is D_dB alone (minus p0), whatever M is
    ppo = _ppo("mappo", sidelobe_weight_schedule=[[0, 0.0]])
    env = ppo.env
    env.set_sidelobe_weight(1.0)
    assert env.core.config.sidelobe_weight == 1.0
    seen = []
    orig = env.step

    def recording_step(a):
        out = orig(a)
        seen.append((out[2].clone(), out[5]["D_dB"].clone(), out[5]["M_dB"].clone()))
        return out

    env.step = recording_step
    st = ppo.update()
    assert st["sidelobe_weight"] == 0.0 and env.config.sidelobe_weight == 0.0
    r, d, m = seen[0]
    assert torch.allclose(r.float(), d.float(), atol=1e-4)  # D alone (Beta actions lie in (0, 1): no penalty)
    assert (m.abs() > 0.1).all()  # though M is not 0 dB
    # the weight follows the schedule in env steps, one value per update
    ppo2 = _ppo("mappo", sidelobe_weight_schedule=[[0, 1.0], [40, 0.0]])
    ws = [ppo2.update()["sidelobe_weight"] for _ in range(3)]  # 20 env steps per update
    assert ws == [1.0, 0.5, 0.0]
    assert "sidelobe_weight" not in _ppo("mappo").update()


def test_difference_reward_trains_one_value_per_uav():
    env = marl_vaa.SwarmVectorEnv(num_envs=2, seed=0, max_cycles=8, agent_reward="difference", **FAST_ENV)
    cfg = PPOConfig(wiring="mappo", critic="local", num_envs=2, rollout_steps=10, bptt_chunk=5, epochs=2,
                    total_env_steps=60, gamma=0.0)
    ppo = RecurrentPPO(env, cfg, seed=0)
    seen = []
    orig = env.step

    def recording_step(a):
        out = orig(a)
        seen.append((out[2].clone(), out[5]["agent_rewards"].clone()))
        return out

    env.step = recording_step
    s, _ = ppo.rollout()
    assert s["rewards"].shape == (10, 2, 8)  # [T, B, one critic row per UAV]
    stored = torch.stack([a for _, a in seen]).float()
    assert torch.equal(s["rewards"], stored)  # gamma = 0: each UAV learns its own difference reward
    assert not torch.equal(stored, torch.stack([r for r, _ in seen]).float().unsqueeze(-1).expand_as(stored))
    st = ppo.update()
    assert all(torch.isfinite(torch.tensor(v)) for k, v in st.items() if k.startswith("loss/"))
    swarm = torch.stack([r for r, _ in seen[10:]]).float()  # the update's rollout
    assert st["reward_mean"] == pytest.approx(float(swarm.mean()), rel=1e-5)  # logged: the swarm's reward
    for wiring, critic in (("mappo", "centralised"), ("ppo_la", "centralised")):
        env2 = marl_vaa.SwarmVectorEnv(num_envs=2, seed=0, max_cycles=8, agent_reward="difference", **FAST_ENV)
        with pytest.raises(ValueError, match="needs one value per UAV: allowed: wiring mappo with critic: local"):
            RecurrentPPO(env2, PPOConfig(wiring=wiring, critic=critic, num_envs=2, rollout_steps=10, bptt_chunk=5),
                         seed=0)
