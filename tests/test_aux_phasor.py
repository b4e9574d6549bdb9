"""The auxiliary phasor target of recurrent PPO (``train.aux_phasor``): the hold phasor the core records,
the clairvoyant weights it gives, the head (or separate predictor) and loss that fit it, and policy files that carry
them."""

import math

import pytest
import torch

import marl_vaa
from marl_vaa.algos.policies import load_policy, save_policy
from marl_vaa.algos.ppo import PPOConfig, RecurrentPolicy, RecurrentPPO
from marl_vaa.algos.references import (ClairvoyantConsensusPolicy, ClairvoyantLocalPolicy, _hold,
                                       consensus_ceiling_weights, local_ceiling_weights)
from marl_vaa.physics.array import hold_phasor, rotate_phasor

FAST_ENV = dict(preset="realistic-8", info_oracle=False, sampler_params={"n_points": 256, "antipodal": True},
                reward="db", beam_substeps=2, max_cycles=8)


def test_hold_phasor_gives_the_clairvoyant_weights():
    g = torch.Generator().manual_seed(0)
    delta = torch.rand(3, 4, 6, generator=g, dtype=torch.float64) * 2 * math.pi
    a = torch.tensor([0.125, 0.25, 0.375, 0.25], dtype=torch.float64)
    z = hold_phasor(delta, a)
    assert torch.allclose(z[..., 0].clamp_min(0), local_ceiling_weights(delta, a))
    zr = hold_phasor(delta, a, rotate=True)
    assert torch.allclose(zr[..., 0].clamp_min(0), consensus_ceiling_weights(delta, a))
    assert torch.allclose(zr.pow(2).sum(-1), z.pow(2).sum(-1))  # a rotation keeps each magnitude
    assert torch.allclose(zr[..., 1].sum(-1), torch.zeros(3, dtype=torch.float64), atol=1e-12)  # swarm phase 0


@pytest.mark.parametrize("shared, ceiling", [("centroid", ClairvoyantLocalPolicy), ("phasor", ClairvoyantConsensusPolicy)])
def test_core_records_the_phasor_of_the_hold_it_scored(shared, ceiling):
    """max(0, Re) of what a step records is the clairvoyant weight computed before it from the peeked hold."""
    env = marl_vaa.SwarmVectorEnv(num_envs=3, seed=1, shared=shared, **FAST_ENV)
    obs, state, _ = env.reset(seed=1)
    assert env.core.hold_phasor is None
    env.step(torch.ones(3, env.n_agents))
    assert env.core.hold_phasor is None  # recorded only when asked
    env.core.record_hold_phasor = True
    for _ in range(3):
        w = ceiling().act(obs, state, env.core, torch.zeros(3))
        obs, state, *_ = env.step(torch.rand(3, env.n_agents))
        assert env.core.hold_phasor.shape == (3, env.n_agents, 2)
        assert torch.allclose(env.core.hold_phasor[..., 0].clamp_min(0).to(w.dtype), w, atol=1e-5)


def test_estimate_frame_rotates_by_the_shared_phase_each_uav_observed():
    """``hold_phasor_frame: estimate``: the recorded phasor is z_i exp(-j psi_hat_i), psi_hat_i the phase of the
    shared phasor in UAV i's observation at the decision instant (its cos_psi, sin_psi columns)."""
    env = marl_vaa.SwarmVectorEnv(num_envs=3, seed=2, shared="phasor", **FAST_ENV)
    obs, state, _ = env.reset(seed=2)
    env.core.record_hold_phasor, env.core.hold_phasor_frame = True, "estimate"
    names = env.core.feature_names()
    for _ in range(3):
        _, delta, a = _hold(env.core)
        psi_hat = torch.atan2(obs[..., names.index("sin_psi")], obs[..., names.index("cos_psi")]).double()
        expected = rotate_phasor(hold_phasor(delta, a), psi_hat)
        obs, state, *_ = env.step(torch.rand(3, env.n_agents))
        assert torch.allclose(env.core.hold_phasor.double(), expected, atol=1e-5)
        # not the swarm frame: rotating by the true phase of the swarm's sum gives another target
        assert not torch.allclose(env.core.hold_phasor.double(), hold_phasor(delta, a, rotate=True).double(), atol=1e-3)
    env.core.hold_phasor_frame = "observed"
    with pytest.raises(ValueError, match="unknown hold_phasor_frame 'observed'; allowed: swarm, estimate"):
        env.step(torch.rand(3, env.n_agents))


def test_rotate_phasor_is_multiplication_by_exp_minus_j_psi():
    z = torch.tensor([[0.3, -0.4], [1.0, 0.0]], dtype=torch.float64)
    psi = torch.tensor([0.7, -2.0], dtype=torch.float64)
    c = torch.complex(z[:, 0], z[:, 1]) * torch.exp(-1j * psi)
    assert torch.allclose(rotate_phasor(z, psi), torch.stack([c.real, c.imag], -1))


def test_estimate_frame_needs_the_shared_phasor(tmp_path):
    import copy

    from conftest import TINY_TRAIN
    from marl_vaa.train import load_train_config

    msg = "aux_phasor_frame 'estimate' rotates the target by the shared phasor's phase, which shared='centroid'"
    data = copy.deepcopy(TINY_TRAIN)
    data["train"] = {**data.get("train", {}), "aux_phasor": 0.5, "aux_phasor_frame": "estimate"}
    data["env"] = {**data.get("env", {}), "shared": "centroid"}
    with pytest.raises(ValueError, match=msg):
        load_train_config(data=data)
    with pytest.raises(ValueError, match=msg):
        _ppo(aux_phasor_frame="estimate")
    with pytest.raises(ValueError, match="unknown aux_phasor_frame 'true'; allowed: swarm, estimate"):
        PPOConfig(aux_phasor_frame="true").validate()
    data["env"]["shared"] = "phasor"
    assert load_train_config(data=data).ppo_config().aux_phasor_frame == "estimate"


def _ppo(aux=0.5, **kw):
    env = marl_vaa.SwarmVectorEnv(num_envs=4, seed=0, **FAST_ENV)
    cfg = PPOConfig(wiring="mappo", num_envs=4, rollout_steps=8, bptt_chunk=4, epochs=4, minibatches=2, lr=3e-3,
                    total_env_steps=10_000, hidden=16, aux_phasor=aux, **kw)
    return env, RecurrentPPO(env, cfg, seed=0)


def test_aux_loss_is_logged_and_learnt():
    env, ppo = _ppo()
    stats = [ppo.update() for _ in range(12)]
    assert all("loss/aux_loss" in s and "loss/aux_r2" in s for s in stats)
    r2 = [s["loss/aux_r2"] for s in stats]  # the head's fit: 1 - squared error / the targets' variance
    assert r2[0] < 0.1 and sum(r2[-4:]) / 4 > 0.25, r2
    _, plain = _ppo(aux=0.0)
    assert plain.net.aux_head is None and not plain.env.core.record_hold_phasor
    assert "loss/aux_loss" not in plain.update()


def test_a_checkpoint_whose_core_predates_the_target_resumes():
    """A checkpoint's pickled core from before the hold phasor was recorded (no record_hold_phasor, hold_phasor or
    hold_phasor_frame) loads and the resumed trainer records the target again."""
    from marl_vaa.core import SwarmCore

    _, ppo = _ppo()
    ppo.update()
    d = ppo.state_dict()
    st = d["env"].core.__getstate__()
    for k in ("record_hold_phasor", "hold_phasor", "hold_phasor_frame"):
        st.pop(k)
    old = SwarmCore.__new__(SwarmCore)
    old.__setstate__(st)
    assert old.record_hold_phasor is False and old.hold_phasor_frame == "swarm"
    old.step(torch.rand(old.B, old.N))  # a plain core steps
    d["env"].core = old
    _, resumed = _ppo()
    resumed.load_state_dict(d)
    assert resumed.env.core is old and old.record_hold_phasor
    assert "loss/aux_r2" in resumed.update() and old.hold_phasor is not None


def test_policy_file_carries_the_aux_head(tmp_path):
    env, ppo = _ppo()
    ppo.update()
    pol = load_policy(save_policy(ppo.net, tmp_path / "p.pt", meta={"obs_dim": env.obs_dim}))
    assert pol.net.ctor_args()["aux_phasor"] is True
    assert torch.equal(pol.net.aux_head.weight, ppo.net.aux_head.weight)
    obs, state, _ = env.reset(seed=3)
    ref = RecurrentPolicy(ppo.net)
    for p in (pol, ref):
        p.reset(4)
    assert torch.equal(pol.act(obs, state, env.core, torch.ones(4)), ref.act(obs, state, env.core, torch.ones(4)))


@pytest.mark.parametrize("kw, msg", [
    (dict(wiring="ppo_la"), "aux_phasor needs one actor row per UAV: allowed: mappo, or ppo_la with actor: shared"),
    (dict(aux_phasor=-1.0), "aux_phasor must be a finite number >= 0, got -1.0"),
    (dict(aux_phasor=True), "aux_phasor must be a finite number >= 0, got True"),  # (YAML's yes / true)
    (dict(ent_coef=True), "ent_coef must be a finite number >= 0, got True"),
])
def test_aux_phasor_refused_where_it_cannot_apply(kw, msg):
    with pytest.raises(ValueError, match=msg):
        PPOConfig(**{"aux_phasor": 0.5, **kw}).validate()


@pytest.mark.parametrize("recurrent, window", [(True, 0), (False, 0), (False, 3)])
def test_predicted_actor_steps_as_it_runs_over_a_sequence(recurrent, window):
    """PredictedActor keeps the predictor's and the policy's states side by side: stepping one step at a time
    (as acting does) gives the outputs of one call over the sequence (as learning does), an episode start included."""
    from marl_vaa.algos.networks import PredictedActor

    torch.manual_seed(0)
    net = PredictedActor(5, 2, 8, head_std=0.5, recurrent=recurrent, input_norm=True, window=window)
    net.norm.update(torch.randn(100, 5) * 3 + 1)
    T, M = 7, 3
    x, starts = torch.randn(T, M, 5), torch.zeros(T, M)
    starts[0], starts[4, 1] = 1.0, 1.0
    whole, hc_whole = net(x, net.initial_state(M, "cpu"), starts)
    hc, steps = net.initial_state(M, "cpu"), []
    for t in range(T):
        out, hc = net(x[t:t + 1], hc, starts[t:t + 1])
        steps.append(out)
    assert torch.allclose(torch.cat(steps), whole, atol=1e-6)
    assert all(torch.allclose(a, b, atol=1e-6) for a, b in zip(hc, hc_whole))
    assert hc[0].shape[-1] == net.state_size == net.predictor.state_size + net.policy.state_size


def test_the_policy_gradient_stops_at_the_prediction_which_the_actor_reads():
    from marl_vaa.algos.networks import ActorCritic

    torch.manual_seed(0)
    net = ActorCritic("mappo", 4, 6, 30, 8, per_uav_dim=3, aux_phasor=True, aux_net="predictor")
    assert net.aux_head is None and net.has_aux and net.actor.policy.in_dim == 6 + 2
    x, starts = torch.randn(5, 4, 6), torch.ones(5, 4)
    out, _, pred = net.actor_forward(x, net.actor.initial_state(4, "cpu"), starts)
    out.sum().backward()
    predictor = list(net.actor.predictor.parameters())
    assert all(p.grad is None for p in predictor)  # the actor's loss leaves the predictor alone
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.actor.policy.parameters())
    pred.pow(2).sum().backward()
    assert all(p.grad is not None for p in predictor)
    with torch.no_grad():  # the actor reads the prediction: another predictor gives other actions
        before, _ = net.actor(x, net.actor.initial_state(4, "cpu"), starts)
        net.actor.predictor.head.bias.add_(1.0)
        after, _ = net.actor(x, net.actor.initial_state(4, "cpu"), starts)
    assert not torch.allclose(before, after)
    groups = net.grad_groups()  # clipped apart: the predictor's gradient does not shrink the policy's step
    assert [len(g) for g in groups] == [len(list(net.parameters())) - len(predictor), len(predictor)]


def test_the_predictor_learns_and_its_policy_file_acts_the_same(tmp_path):
    env, ppo = _ppo(aux_phasor_net="predictor")
    stats = [ppo.update() for _ in range(12)]
    r2 = [s["loss/aux_r2"] for s in stats]  # the predictor's fit
    assert r2[0] < 0.1 and sum(r2[-4:]) / 4 > 0.25, r2
    pol = load_policy(save_policy(ppo.net, tmp_path / "p.pt", meta={"obs_dim": env.obs_dim}))
    assert pol.net.ctor_args()["aux_net"] == "predictor"
    obs, state, _ = env.reset(seed=3)
    ref = RecurrentPolicy(ppo.net)
    for p in (pol, ref):
        p.reset(4)
    for _ in range(3):  # the predictor's state is carried between steps
        w = pol.act(obs, state, env.core, torch.zeros(4))
        assert torch.equal(w, ref.act(obs, state, env.core, torch.zeros(4)))
        obs, state, *_ = env.step(w)
    from marl_vaa.algos.networks import ActorCritic
    old = ppo.net.ctor_args()
    del old["aux_net"]  # a file from before the predictor: its actor is the plain one with the head
    assert ActorCritic(**old).aux_net == "head"


def test_the_prediction_prior_starts_the_actor_at_the_rule_on_its_prediction():
    """``actor_prior: prediction``: with the head's outputs at 0 the Beta mean's weight is min(1, max(0, Re z_hat))
    of the prediction (margin included), alpha and beta stay > 1, the head moves the mean, and the gradient of the
    log-probability stops at the prediction."""
    from marl_vaa.algos.networks import ActorCritic, beta_params, margin_weights

    torch.manual_seed(0)
    net = ActorCritic("mappo", 4, 6, 30, 8, per_uav_dim=3, aux_phasor=True, aux_net="predictor",
                      actor_prior="prediction", action_margin=0.1)
    x, starts = torch.randn(5, 4, 6), torch.ones(5, 4)
    with torch.no_grad():
        net.actor.predictor.head.weight.mul_(10.0)  # predictions on both sides of 0 and above 1
        net.actor.head.weight.zero_()
        net.actor.head.bias.zero_()
        out, _, pred = net.actor_forward(x, net.actor.initial_state(4, "cpu"), starts)
        a, b = beta_params(out)
        assert (a > 1).all() and (b > 1).all()
        w = margin_weights(a / (a + b), 0.1)
        assert (pred[..., 0] < 0).any() and (pred[..., 0] > 1).any()
        assert torch.allclose(w[..., 0], pred[..., 0].clamp(0, 1), atol=2e-3)
        net.actor.head.bias.copy_(torch.tensor([1.0, 0.0]))  # u > 0: the mean moves up from the rule's
        a2, b2 = beta_params(net.actor_forward(x, net.actor.initial_state(4, "cpu"), starts)[0])
        assert (a2 / (a2 + b2) > a / (a + b)).all()
    out, _, pred = net.actor_forward(x, net.actor.initial_state(4, "cpu"), starts)
    a, b = beta_params(out)
    torch.distributions.Beta(a, b).log_prob(torch.full_like(a, 0.3)).sum().backward()
    assert all(p.grad is None for p in net.actor.predictor.parameters())
    assert net.actor.head.weight.grad.abs().sum() > 0
    assert net.ctor_args()["actor_prior"] == "prediction"
    with pytest.raises(ValueError, match="actor_prior 'prediction' centres the actor on the predictor's weight: "
                                         "allowed with aux_phasor_net: predictor, got aux_phasor_net head"):
        ActorCritic("mappo", 4, 6, 30, 8, per_uav_dim=3, aux_phasor=True, actor_prior="prediction")
    with pytest.raises(ValueError, match="actor_prior 'prediction' centres the actor on the predictor's weight: "
                                         "allowed with aux_phasor_net: predictor, got aux_phasor_net head"):
        PPOConfig(aux_phasor=0.5, actor_prior="prediction").validate()
    with pytest.raises(ValueError, match="unknown actor_prior 'rule'; allowed: none, prediction"):
        PPOConfig(actor_prior="rule").validate()


def test_prior_concentration_narrows_the_untrained_actor_around_the_same_rule():
    """``prior_concentration`` c: the same Beta mean (the rule's weight) with alpha + beta about c times larger, so the
    weight's std about 1/sqrt(c) of the default's; a policy file keeps c, and c != 1 without the prior is refused."""
    from marl_vaa.algos.networks import ActorCritic, beta_params, beta_std

    def build(c):
        torch.manual_seed(0)
        return ActorCritic("mappo", 4, 6, 30, 8, per_uav_dim=3, aux_phasor=True, aux_net="predictor",
                           actor_prior="prediction", action_margin=0.1, prior_concentration=c)

    x, starts = torch.randn(5, 4, 6), torch.ones(5, 4)
    with torch.no_grad():
        (a1, b1), (a16, b16) = (beta_params(net.actor_forward(x, net.actor.initial_state(4, "cpu"), starts)[0])
                                for net in (build(1.0), build(16.0)))
    assert torch.allclose(a16 / (a16 + b16), a1 / (a1 + b1), atol=1e-6)  # centred on the same weight
    ratio = beta_std(a16, b16) / beta_std(a1, b1)
    assert ((ratio > 0.2) & (ratio < 0.3)).all()  # about 1/4
    args = build(16.0).ctor_args()
    assert args["prior_concentration"] == 16.0 and "prior_concentration" not in build(1.0).ctor_args()
    assert ActorCritic(**args).actor.concentration == 16.0
    with pytest.raises(ValueError, match="prior_concentration scales the Beta centred on the predictor's weight: "
                                         "allowed other than 1 with actor_prior: prediction, got actor_prior none"):
        PPOConfig(prior_concentration=4.0).validate()
    with pytest.raises(ValueError, match=r"prior_concentration must be a number in \[1, 1000\]"):
        PPOConfig(aux_phasor=0.5, aux_phasor_net="predictor", actor_prior="prediction",
                  prior_concentration=0.5).validate()


def test_a_prior_learner_trains_and_starts_at_its_rule():
    env, ppo = _ppo(aux_phasor_net="predictor", actor_prior="prediction", action_margin=0.1)
    obs, state, _ = env.reset(seed=4)
    pol = RecurrentPolicy(ppo.net)
    pol.reset(4)
    w = pol.act(obs, state, env.core, torch.ones(4))
    x = ppo.net.actor_input(obs.float(), state.float()).reshape(1, 4 * env.n_agents, -1)
    with torch.no_grad():
        _, _, pred = ppo.net.actor.trunk_and_prediction(x, ppo.net.actor.initial_state(x.shape[1], "cpu"),
                                                        torch.ones(1, x.shape[1]))
    assert torch.allclose(w.float(), pred[0, :, 0].clamp(0, 1).view(4, -1), atol=0.02)  # the head starts near 0
    stats = [ppo.update() for _ in range(3)]
    assert all(math.isfinite(s["loss/policy_loss"]) and math.isfinite(s["loss/aux_r2"]) for s in stats)


@pytest.mark.parametrize("kw, msg", [
    (dict(aux_phasor=0.0), "aux_phasor_net 'predictor' is trained by the auxiliary loss and read by mappo's actor: "
                           "allowed with wiring mappo and aux_phasor > 0, got wiring mappo with aux_phasor 0.0"),
    (dict(wiring="ppo_la", actor="shared"), "aux_phasor_net 'predictor' is trained by the auxiliary loss and read "
                                            "by mappo's actor: allowed with wiring mappo and aux_phasor > 0"),
    (dict(aux_phasor_net="lstm"), "unknown aux_phasor_net 'lstm'; allowed: head, predictor"),
])
def test_predictor_refused_where_it_cannot_apply(kw, msg):
    with pytest.raises(ValueError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        PPOConfig(**{"aux_phasor": 0.5, "aux_phasor_net": "predictor", **kw}).validate()


@pytest.mark.parametrize("kw, got", [
    (dict(wiring="mappo", aux_phasor=False), "got no auxiliary phasor loss"),
    (dict(wiring="ppo_la", actor="shared", aux_phasor=True), "got ppo_la with actor: shared (use aux_phasor_net: head)"),
])
def test_a_network_built_directly_refuses_the_predictor_as_the_config_does(kw, got):
    """The network's refusal starts with the config check's message (one wording), then names what it was given."""
    import re

    from marl_vaa.algos.networks import ActorCritic
    msg = ("aux_phasor_net 'predictor' is trained by the auxiliary loss and read by mappo's actor: allowed with wiring "
           "mappo and aux_phasor > 0, " + got)
    with pytest.raises(ValueError, match=re.escape(msg)):
        ActorCritic(kw.pop("wiring"), 4, 6, 30, 8, per_uav_dim=3, aux_net="predictor", **kw)


@pytest.mark.parametrize("aux_net", ["head", "predictor"])
def test_training_run_logs_the_fit_and_resumes_exactly(tmp_path, aux_net):
    """``train.aux_phasor`` in a training config: progress.csv gets aux_loss and aux_r2, and an interrupted run
    resumed from its checkpoint ends with the same network (the aux head included) as the uninterrupted one."""
    import copy

    from conftest import TINY_TRAIN
    from marl_vaa.runio import torch_load
    from marl_vaa.train import load_train_config, train_recurrent

    def cfg(name):
        data = copy.deepcopy(TINY_TRAIN)
        data["train"] = {**data.get("train", {}), "aux_phasor": 0.5, "aux_phasor_net": aux_net}
        return load_train_config(data={**data, "run_dir": str(tmp_path / name)})

    train_recurrent(cfg("full"), tmp_path / "full", progress=False)
    (tmp_path / "part").mkdir()
    train_recurrent(cfg("part"), tmp_path / "part", progress=False, stop_after_updates=1)
    train_recurrent(cfg("part"), tmp_path / "part", resume=True, progress=False)
    a = torch_load(tmp_path / "full" / "checkpoints" / "latest.pt")["trainer"]["net"]
    b = torch_load(tmp_path / "part" / "checkpoints" / "latest.pt")["trainer"]["net"]
    assert any(k.startswith("aux_head." if aux_net == "head" else "actor.predictor.") for k in a)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    header = (tmp_path / "full" / "progress.csv").read_text().splitlines()[0].split(",")
    assert "aux_loss" in header and "aux_r2" in header


@pytest.mark.parametrize("aux_net", ["head", "predictor"])
def test_aux_regression_stops_after_aux_phasor_until(aux_net):
    """``aux_phasor_until``: learning phases whose rollout ends past it leave the regression out: the predictor's
    parameters (or the head's) stay exactly where they were while the policy keeps learning, and the fit is still
    logged; before it, they move."""
    env, ppo = _ppo(aux_phasor_net=aux_net, aux_phasor_until=64)  # 4 envs x 8 steps: two phases fit it
    net = ppo.net
    fitted = net.actor.predictor if aux_net == "predictor" else net.aux_head
    snap = lambda m: [p.detach().clone() for p in m.parameters()]
    moved = lambda a, b: any(not torch.equal(x, y) for x, y in zip(a, b))
    before = snap(fitted)
    ppo.update()
    ppo.update()  # global_step 64: still fitted
    assert moved(before, snap(fitted))
    frozen, policy = snap(fitted), snap(net.actor.policy if aux_net == "predictor" else net.actor)
    stats = [ppo.update() for _ in range(2)]
    assert not moved(frozen, snap(fitted))
    assert moved(policy, snap(net.actor.policy if aux_net == "predictor" else net.actor))
    assert all(math.isfinite(s["loss/aux_r2"]) for s in stats)


@pytest.mark.parametrize("kw, msg", [
    (dict(aux_phasor=0.0, aux_phasor_until=10), "aux_phasor_until stops the auxiliary regression after that many env "
                                                 "steps: allowed null or an integer >= 0 with aux_phasor > 0, got 10 "
                                                 "with aux_phasor 0.0"),
    (dict(aux_phasor=0.5, aux_phasor_until=-1), "got -1 with aux_phasor 0.5"),
    (dict(aux_phasor=0.5, aux_phasor_until=1.5), "got 1.5 with aux_phasor 0.5"),
])
def test_aux_phasor_until_refused_where_it_cannot_apply(kw, msg):
    with pytest.raises(ValueError, match=msg):
        PPOConfig(**kw).validate()


def test_aux_phasor_pretrain_fits_the_predictor_alone_then_the_policy_learns():
    """``aux_phasor_pretrain``: learning phases whose rollout ends within it move the predictor only (the policy,
    the critic and the value normaliser stay exactly as they were, the fit is logged, no policy statistics);
    after it, PPO updates the policy as usual. The budget counts the pretraining's env steps."""
    env, ppo = _ppo(aux_phasor_net="predictor", actor_prior="prediction", aux_phasor_pretrain=64,
                    aux_phasor_until=64)
    net = ppo.net
    snap = lambda m: [p.detach().clone() for p in m.parameters()]  # noqa: E731
    moved = lambda a, b: any(not torch.equal(x, y) for x, y in zip(a, b))  # noqa: E731
    pred0, pol0, crit0 = snap(net.actor.predictor), snap(net.actor.policy), snap(net.critic)
    stats = [ppo.update() for _ in range(2)]  # 4 envs x 8 steps: 64 env steps, both within the pretraining
    assert ppo.global_step == 64
    assert moved(pred0, snap(net.actor.predictor))
    assert not moved(pol0, snap(net.actor.policy)) and not moved(crit0, snap(net.critic))
    assert float(ppo.value_norm.count) == 0.0  # no value target seen yet
    assert all(math.isfinite(s["loss/aux_r2"]) and "loss/approx_kl" not in s for s in stats)
    pred1, pol1 = snap(net.actor.predictor), snap(net.actor.policy)
    after = ppo.update()  # past it: the policy learns against the (now frozen) predictor
    assert "loss/approx_kl" in after and moved(pol1, snap(net.actor.policy))
    assert not moved(pred1, snap(net.actor.predictor))


def test_aux_phasor_pretrain_gives_many_small_steps_per_rollout():
    """More pretraining minibatches: as many gradient steps per epoch, each on a share of the UAV rows."""
    fits = {}
    for mb in (1, 8):
        _, ppo = _ppo(aux_phasor_net="predictor", aux_phasor_pretrain=320, aux_pretrain_minibatches=mb)
        steps = []
        orig = ppo.opt.step
        ppo.opt.step = lambda *a, **k: (steps.append(1), orig(*a, **k))[1]
        ppo.update()
        fits[mb] = len(steps)
    assert fits == {1: 4, 8: 32}  # epochs 4


def test_sidelobe_schedule_counted_from_the_policys_start():
    """``sidelobe_schedule_from: policy``: the schedule's env steps count from the end of ``aux_phasor_pretrain``
    (the weight holds its first value through the pretraining), so the recipe's schedule shifted by the pretraining
    is the same run as the schedule given in env steps from the start."""
    shifted = dict(aux_phasor_net="predictor", actor_prior="prediction", aux_phasor_pretrain=64, aux_phasor_until=64)
    runs = dict(a=dict(sidelobe_weight_schedule=[[0, 1.0], [64, 0.0]], sidelobe_schedule_from="policy"),
                b=dict(sidelobe_weight_schedule=[[64, 1.0], [128, 0.0]]),
                c=dict(sidelobe_weight_schedule=[[0, 1.0], [64, 0.0]]))  # c: counted from the start
    rows, cfgs = {}, {}
    for k, kw in runs.items():  # one after the other: each trainer seeds torch's global generator
        _, ppo = _ppo(**shifted, **kw)
        rows[k] = [{m: v for m, v in ppo.update().items() if not math.isnan(v)} for _ in range(5)]
        cfgs[k] = ppo.cfg
    # set before each update's rollout, at 0, 32, ..., 128 env steps
    assert [r["sidelobe_weight"] for r in rows["a"]] == [1.0, 1.0, 1.0, 0.5, 0.0]
    assert rows["a"] == rows["b"]
    assert [r["sidelobe_weight"] for r in rows["c"]] == [1.0, 0.5, 0.0, 0.0, 0.0]
    assert cfgs["a"].sidelobe_weight_at(96) == 0.5 and PPOConfig().sidelobe_weight_at(10) is None
    with pytest.raises(ValueError, match="unknown sidelobe_schedule_from 'pretrain'; allowed: start, policy"):
        PPOConfig(sidelobe_schedule_from="pretrain").validate()


@pytest.mark.parametrize("kw, msg", [
    (dict(aux_phasor_pretrain=100), "aux_phasor_pretrain fits a separate predictor before the policy learns: allowed "
                                    "0, or an integer > 0 with aux_phasor_net: predictor, got 100 with aux_phasor_net head"),
    (dict(aux_phasor_pretrain=-1), "aux_phasor_pretrain must be an integer >= 0, got -1"),
    (dict(aux_phasor_net="predictor", aux_phasor_pretrain=400_000), r"aux_phasor_pretrain \(400000\) must be below "
                                                                     r"total_env_steps \(400000\)"),
    (dict(aux_phasor_net="predictor", aux_phasor_pretrain=1000, aux_phasor_until=500),
     r"aux_phasor_until \(500\) stops the regression before aux_phasor_pretrain \(1000\) ends: allowed null or an "
     r"integer >= 1000"),
    (dict(aux_pretrain_minibatches=0), "aux_pretrain_minibatches must be an integer >= 1, got 0"),
])
def test_aux_phasor_pretrain_refused_where_it_cannot_apply(kw, msg):
    with pytest.raises(ValueError, match=msg):
        PPOConfig(aux_phasor=0.5, **kw).validate()


def test_a_predictor_without_the_weight_column_ignores_it_and_its_policy_file_keeps_that(tmp_path):
    """``aux_predictor_input: no_weight``: the predictor reads the actor's row without the UAV's own weight (its
    prediction does not change when only that column does, where the default predictor's does); the policy still
    reads it, and a saved policy rebuilds the same predictor input."""
    from marl_vaa.algos.ppo import predictor_drop

    env, ppo = _ppo(aux_phasor_net="predictor", aux_predictor_input="no_weight")
    names = env.core.feature_names()
    w = names.index("weight")
    assert predictor_drop(ppo.cfg, names) == (w,)
    actor = ppo.net.actor
    assert actor.predictor.in_dim == actor.in_dim - 1 and actor.policy.in_dim == actor.in_dim + 2
    x = torch.randn(3, 5, actor.in_dim)
    y = x.clone()
    y[..., w] += 1.0
    hc, st = actor.initial_state(5, "cpu"), torch.zeros(3, 5)
    assert torch.equal(actor.predict(x, hc, st), actor.predict(y, hc, st))
    _, plain = _ppo(aux_phasor_net="predictor")
    assert not torch.equal(plain.net.actor.predict(x, hc, st), plain.net.actor.predict(y, hc, st))
    ppo.update()
    pol = load_policy(save_policy(ppo.net, tmp_path / "p.pt", meta={"obs_dim": env.obs_dim}))
    assert pol.net.actor.predictor_drop == (w,) and "predictor_drop" not in plain.net.ctor_args()
    assert torch.equal(pol.net.actor.predict(x, hc, st), actor.predict(x, hc, st))


@pytest.mark.parametrize("kw, msg", [
    (dict(aux_predictor_input="no_weight"), "aux_predictor_input 'no_weight' chooses a separate predictor's input: "
                                            "allowed with aux_phasor_net: predictor, got aux_phasor_net head"),
    (dict(aux_phasor_net="predictor", aux_predictor_input="weightless"), "unknown aux_predictor_input 'weightless'; "
                                                                         "allowed: all, no_weight"),
])
def test_aux_predictor_input_refused_where_it_cannot_apply(kw, msg):
    with pytest.raises(ValueError, match=msg):
        PPOConfig(aux_phasor=0.5, **kw).validate()
