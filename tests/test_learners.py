"""Learner variants of recurrent PPO: the shared-parameter centralised actor, the MLP, the local critic,
the wind-input mask, their config errors, old policy files, and a smoke training run of each."""

import copy
import json

import pytest
import torch

import marl_vaa
from marl_vaa.algos.networks import ActorCritic, per_uav_dim
from marl_vaa.algos.policies import load_policy, save_policy
from marl_vaa.algos.ppo import PPOConfig, RecurrentPPO
from marl_vaa.core import WIND_FEATURES

FAST_ENV = dict(preset="paper-8", wind="dryden", wind_params={"intensity": "moderate"}, motion="hold",
                info_oracle=False, sampler_params={"n_points": 256, "antipodal": True}, reward="db")


def _env(num_envs=2, **kw):
    return marl_vaa.SwarmVectorEnv(num_envs=num_envs, seed=0, max_cycles=8, **{**FAST_ENV, **kw})


def _net(env, wiring="ppo_la", hidden=16, **kw):
    torch.manual_seed(0)
    net = ActorCritic(wiring, env.n_agents, env.obs_dim, env.state_dim, hidden,
                      per_uav_dim=per_uav_dim(env.core.feature_names()), **kw)
    for p in net.parameters():  # non-trivial weights (the heads start near zero)
        p.data.normal_(0, 0.5)
    return net


def _actor_seq(net, x_seq):
    """Run the actor over x_seq [T, B, R, in] from a zero state; returns the head output [T, B, R, out]."""
    T, B, R, _ = x_seq.shape
    out, _ = net.actor(x_seq.reshape(T, B * R, -1), net.actor.initial_state(B * R, "cpu"), torch.zeros(T, B * R))
    return out.reshape(T, B, R, -1)


def _states(env, T=3):
    """T global states [T, B, S] and local observations [T, B, N, D] from a few random steps."""
    obs, state, _ = env.reset(seed=1)
    obs_l, st_l = [], []
    for _ in range(T):
        obs_l.append(obs.float())
        st_l.append(state.float())
        obs, state, *_ = env.step(torch.rand(env.num_envs, env.n_agents))
    return torch.stack(st_l), torch.stack(obs_l)


# ---------------------------------------------------------------------- layout of the global state
@pytest.mark.parametrize("extra", [{}, {"observe_velocity": True, "shared": "phasor", "agent_id": True}])
def test_state_rows_are_each_uavs_features_and_the_swarm_wide_ones(extra):
    env = _env(**extra)
    net = _net(env, actor="shared")
    obs, state, _ = env.reset(seed=0)
    P = net.per_uav_dim
    names = env.core.feature_names()
    assert names[P:P + len(WIND_FEATURES)] == WIND_FEATURES  # per-UAV block first, then the wind estimate
    rows = net.state_rows(state.float())
    assert rows.shape == (2, env.n_agents, P + net.global_dim) and net.global_dim == len(WIND_FEATURES) + 3
    assert torch.allclose(rows[..., :P], obs[..., :P].float())  # UAV i's block of the state = its own features
    assert torch.allclose(rows[..., P:P + 3], obs[..., P:P + 3].float())  # the shared wind estimate
    assert torch.equal(rows[:, 0, P:], rows[:, 5, P:])  # swarm-wide part identical for every UAV


# ---------------------------------------------------------------------- shared centralised actor
@pytest.mark.parametrize("pool", ["mean", "attention"])
def test_shared_actor_is_permutation_equivariant_and_sees_the_whole_swarm(pool):
    env = _env()
    net = _net(env, actor="shared", pool=pool)
    assert (net.rows, net.act_dim) == (env.n_agents, 1)
    states, _ = _states(env)
    N, P = env.n_agents, net.per_uav_dim
    x = torch.stack([net.actor_input(None, s) for s in states])  # [T, B, N, in]
    base = _actor_seq(net, x)
    perm = torch.randperm(N, generator=torch.Generator().manual_seed(3))
    blocks = states[..., : N * P].reshape(*states.shape[:2], N, P)[..., perm, :]
    permuted = torch.cat([blocks.reshape(*states.shape[:2], N * P), states[..., N * P:]], -1)
    xp = torch.stack([net.actor_input(None, s) for s in permuted])
    out = _actor_seq(net, xp)
    assert torch.allclose(out, base[:, :, perm], atol=1e-5)  # permuting the UAVs permutes their outputs
    changed = x.clone()
    changed[:, :, 3, :P] += 1.0  # UAV 3's features only
    other = _actor_seq(net, changed)
    assert not torch.allclose(other[:, :, 0], base[:, :, 0], atol=1e-4)  # UAV 0 sees UAV 3: centralised


def test_flat_ppo_la_is_the_paper_network():
    env = _env()
    net = _net(env)
    assert (net.rows, net.act_dim, net.critic_rows) == (1, env.n_agents, 1)
    _, state, _ = env.reset(seed=0)
    assert torch.equal(net.actor_input(None, state.float()), state.float().unsqueeze(1))


# ---------------------------------------------------------------------- mappo variants stay decentralised
@pytest.mark.parametrize("kw", [{}, {"recurrent": False}, {"window": 3}, {"critic": "local"}, {"wind_input": "zeros"}])
def test_mappo_variants_execute_decentralised(kw):
    env = _env()
    net = _net(env, "mappo", **kw)
    states, obs = _states(env)
    x = torch.stack([net.actor_input(o, s) for o, s in zip(obs, states)])
    base = _actor_seq(net, x)
    for j in (0, 5):
        changed = x.clone()
        changed[:, :, j] += torch.randn_like(changed[:, :, j])
        out = _actor_seq(net, changed)
        others = [i for i in range(env.n_agents) if i != j]
        assert torch.equal(out[:, :, others], base[:, :, others])
        assert not torch.allclose(out[:, :, j], base[:, :, j])
    other_state = torch.randn_like(states[0])
    assert torch.equal(net.actor_input(obs[0], other_state), net.actor_input(obs[0], states[0]))


def test_mlp_variant_has_no_recurrent_state():
    env = _env()
    net = _net(env, "mappo", recurrent=False)
    h, c = net.actor.initial_state(16, "cpu")
    assert h.numel() == 0 and c.numel() == 0 and net.actor.state_size == 0 and net.critic.state_size == 0
    assert not any("lstm" in k for k in net.state_dict())
    _, obs = _states(env)
    seq = _actor_seq(net, obs)
    alone = _actor_seq(net, obs[2:])  # the last step without its history
    assert torch.allclose(seq[2], alone[0], atol=1e-6)
    lstm = _net(env, "mappo")
    assert not torch.allclose(_actor_seq(lstm, obs)[2], _actor_seq(lstm, obs[2:])[0], atol=1e-4)  # the LSTM remembers


@pytest.mark.parametrize("wiring,kw", [("mappo", {}), ("ppo_la", {"actor": "shared"})])
def test_local_critic_sees_only_the_uavs_row(wiring, kw):
    env = _env()
    net = _net(env, wiring, critic="local", **kw)
    assert net.critic_rows == env.n_agents
    states, obs = _states(env)
    xc = torch.stack([net.critic_input(o, s) for o, s in zip(obs, states)])  # [T, B, N, in]
    if wiring == "mappo":
        assert torch.equal(xc, obs)
    else:
        assert torch.equal(xc, torch.stack([net.state_rows(s) for s in states]))
    T, B, N, _ = xc.shape

    def values(x):
        v, _ = net.critic(x.reshape(T, B * N, -1), net.critic.initial_state(B * N, "cpu"), torch.zeros(T, B * N))
        return v.reshape(T, B, N)

    base = values(xc)
    changed = xc.clone()
    changed[:, :, 2] += 1.0
    out = values(changed)
    assert torch.equal(out[:, :, [0, 1, 3]], base[:, :, [0, 1, 3]]) and not torch.allclose(out[:, :, 2], base[:, :, 2])


@pytest.mark.parametrize("wiring,kw", [("mappo", {}), ("ppo_la", {}), ("ppo_la", {"actor": "shared"})])
def test_wind_input_zeros_removes_the_wind_estimate_from_the_actor(wiring, kw):
    env = _env()
    net = _net(env, wiring, wind_input="zeros", **kw)
    obs, state, _ = env.reset(seed=0)
    obs, state = obs.float(), state.float()
    ref = net.actor_input(obs, state)
    P, NP = net.per_uav_dim, env.n_agents * net.per_uav_dim
    obs2, state2 = obs.clone(), state.clone()
    obs2[..., P:P + 3] = torch.randn(3)
    state2[..., NP:NP + 3] = obs2[0, 0, P:P + 3]
    assert torch.equal(net.actor_input(obs2, state2), ref)  # the wind columns do not reach the actor
    assert not torch.equal(_net(env, wiring, **kw).actor_input(obs2, state2), _net(env, wiring, **kw).actor_input(obs, state))
    assert torch.equal(net.critic_input(obs2, state2)[..., NP:NP + 3], state2.unsqueeze(1)[..., NP:NP + 3])


# ---------------------------------------------------------------------- config errors
@pytest.mark.parametrize("kw,match", [
    (dict(actor="tree"), "unknown actor 'tree'; allowed: flat, shared"),
    (dict(critic="central"), "unknown critic 'central'; allowed: centralised, local"),
    (dict(pool="max"), "unknown pool 'max'; allowed: mean, attention"),
    (dict(wind_input="noise"), "unknown wind_input 'noise'; allowed: observed, zeros"),
    (dict(recurrent="yes"), "recurrent must be true or false"),
    (dict(window=1), "window must be 0 .* or an integer >= 2"),
    (dict(window=2.5), "window must be 0 .* or an integer >= 2"),
    (dict(wiring="mappo", actor="shared"), "applies to ppo_la only"),
    (dict(wiring="ppo_la", critic="local"), "critic 'local' needs one actor row per UAV"),
])
def test_new_fields_give_clear_errors(kw, match):
    with pytest.raises(ValueError, match=match.replace("(", r"\(") if ".*" not in match else match):
        PPOConfig(**kw).validate()


def test_bad_field_from_a_training_config_is_one_line(tiny_train):
    from marl_vaa.train import load_train_config

    with pytest.raises(ValueError) as e:
        load_train_config(data=tiny_train, sets=["train.critic=global"])
    assert "\n" not in str(e.value) and "allowed: centralised, local" in str(e.value)


# ---------------------------------------------------------------------- old files and configs
OLD_KEYS = {"actor.encoder.0.weight", "actor.encoder.0.bias", "actor.encoder.2.weight", "actor.encoder.2.bias",
            "actor.lstm.weight_ih_l0", "actor.lstm.weight_hh_l0", "actor.lstm.bias_ih_l0", "actor.lstm.bias_hh_l0",
            "actor.head.weight", "actor.head.bias"}
OLD_KEYS |= {k.replace("actor.", "critic.") for k in OLD_KEYS}


@pytest.mark.parametrize("wiring", ["mappo", "ppo_la"])
def test_old_format_policy_file_loads_and_acts_the_same(wiring, tmp_path):
    env = _env()
    net = ActorCritic(wiring, env.n_agents, env.obs_dim, env.state_dim, 16)  # the defaults: the old network
    assert set(net.state_dict()) == OLD_KEYS
    old = {"format": 1, "kind": "recurrent_ppo", "algo": wiring, "meta": {"obs_dim": env.obs_dim},
           "ctor": {"wiring": wiring, "n_agents": env.n_agents, "obs_dim": env.obs_dim, "state_dim": env.state_dim,
                    "hidden": 16},  # a policy file written before the actor / critic options existed
           "state_dict": net.state_dict()}
    torch.save(old, tmp_path / "old.pt")
    pol = load_policy(tmp_path / "old.pt")
    assert pol.net.ctor_args()["actor"] == "flat" and pol.net.ctor_args()["critic"] == "centralised"
    obs, state, _ = env.reset(seed=0)
    from marl_vaa.algos.ppo import RecurrentPolicy

    ref = RecurrentPolicy(copy.deepcopy(net))
    for p in (pol, ref):
        p.reset(2)
    starts = torch.ones(2)
    assert torch.equal(pol.act(obs, state, env.core, starts), ref.act(obs, state, env.core, starts))


def test_bundled_configs_parse_with_the_old_defaults():
    from marl_vaa.train import load_train_config

    for name in ("mappo-paper-8", "ppo_la-paper-8", "ppo_la-paper-16"):
        cfg = load_train_config(f"configs/{name}.yaml").ppo_config()
        assert (cfg.actor, cfg.critic, cfg.recurrent, cfg.wind_input) == ("flat", "centralised", True, "observed")


# ---------------------------------------------------------------------- smoke training of each variant
VARIANTS = [
    ("mappo", {"recurrent": False}),
    ("mappo", {"window": 4}),
    ("mappo", {"action_margin": 0.1}),
    ("mappo", {"critic": "local"}),
    ("mappo", {"wind_input": "zeros"}),
    ("ppo_la", {"actor": "shared"}),
    ("ppo_la", {"actor": "shared", "pool": "attention", "critic": "local"}),
    ("ppo_la", {"recurrent": False}),
    ("ppo_la", {"actor": "shared", "window": 3}),
]


@pytest.mark.parametrize("wiring,kw", VARIANTS)
def test_smoke_training_of_each_variant(wiring, kw, tmp_path):
    env = _env()
    cfg = PPOConfig(wiring=wiring, num_envs=2, rollout_steps=10, bptt_chunk=5, epochs=2, total_env_steps=40,
                    lr_schedule="kl_adaptive", **kw)
    ppo = RecurrentPPO(env, cfg, seed=0)
    before = copy.deepcopy(ppo.net.state_dict())
    for _ in range(2):
        st = ppo.update()
    assert all(torch.isfinite(torch.tensor(v)) for k, v in st.items() if k.startswith("loss/"))
    assert {"loss/entropy", "loss/approx_kl", "loss/explained_variance", "loss/action_std"} <= set(st)
    assert any(not torch.equal(before[k], v) for k, v in ppo.net.state_dict().items())
    path = save_policy(ppo.net, tmp_path / "p.pt", meta={"obs_dim": env.obs_dim})
    pol = load_policy(path)
    assert pol.net.ctor_args() == ppo.net.ctor_args()
    obs, state, _ = env.reset(seed=0)
    pol.reset(2)
    w = pol.act(obs, state, env.core, torch.ones(2))
    assert w.shape == (2, env.n_agents) and bool(((w >= 0) & (w <= 1)).all())
    assert pol.decentralised == (wiring == "mappo")


# ---------------------------------------------------------------------- the ablation command
def _tiny_configs(tmp_path, tiny_train):
    import yaml

    cfgs = tmp_path / "configs"
    cfgs.mkdir()
    for stem, algo, extra in (("mappo", "mappo", {}), ("ppo_la_shared", "ppo_la", {"actor": "shared"})):
        data = copy.deepcopy(tiny_train)
        data["algo"] = algo
        data["train"].update(extra)
        (cfgs / f"{stem}-paper-8.yaml").write_text(yaml.safe_dump(data))
    return cfgs


def test_ablation_trains_evaluates_tabulates_and_reuses(tmp_path, tiny_train):
    from marl_vaa.experiments import ablation
    from marl_vaa.train import train

    cfgs = _tiny_configs(tmp_path, tiny_train)
    calls, logs = [], []

    def counting(tc, **kw):
        calls.append(tc.run_dir)
        return train(tc, **kw)

    def small_eval(policy, env_config, episodes, **kw):
        return ablation.evaluate_policy(policy, env_config=env_config.replace(max_cycles=6), episodes=episodes, **kw)

    kw = dict(preset="paper-8", variants=["mappo", "mappo-mlp", "ppo_la-shared"], seeds=[0, 1], env_steps=20,
              episodes=2, out=tmp_path / "out", references=("phase_rule",), configs=cfgs, log=logs.append,
              trainer=counting, evaluate=small_eval)
    res = ablation.run_ablation(**kw)
    assert len(calls) == 6 and (tmp_path / "out" / "runs" / "mappo-mlp-paper-8-s1" / "tb").is_dir()
    assert set(res["variants"]) == {"mappo", "mappo-mlp", "ppo_la-shared"} and "phase_rule" in res["references"]
    table = ablation.ablation_table(res)
    assert table.count("\n") == 2 + 4 and " ± " in table  # two seeds: a CI per cell
    assert "Nearly silent" not in table and all(p["off_fraction"] == 0.0 for p in res["variants"]["mappo"]["seeds"].values())
    quiet = copy.deepcopy(res)
    quiet["variants"]["mappo"]["seeds"][1]["off_fraction"] = 0.95
    assert "Nearly silent (the policy switches off at least 90% of the UAVs on the held-out episodes, weight < 0.01): " \
           "mappo seed 1 (95%)." in ablation.ablation_table(quiet)
    curves = ablation.curve_table(res)
    assert curves.count("\n") == 2 + 3 and "| - |" not in curves  # entropy, KL, ... read from every run
    again = ablation.run_ablation(**kw)  # everything reused: no training, same numbers
    assert len(calls) == 6 and again["variants"]["mappo"]["seeds"] == res["variants"]["mappo"]["seeds"]
    with pytest.raises(ValueError, match="different config"):
        ablation.run_ablation(**{**kw, "env_steps": 40})
    with pytest.raises(ValueError, match="unknown variant"):
        ablation.run_ablation(**{**kw, "variants": ["mappo-lstm"]})


def test_plan_run_reuses_extends_resumes_or_trains_and_refuses_a_stale_checkpoint_only_when_asked(tmp_path, tiny_train):
    from marl_vaa.experiments import ablation
    from marl_vaa.experiments.runs import plan_run
    from marl_vaa.train import train

    tiny_train["checkpoint_every"] = 1
    cfgs = _tiny_configs(tmp_path, tiny_train)
    run_dir = tmp_path / "run"

    def tc(env_steps=40, *sets):
        return ablation.variant_config(ablation.VARIANTS["mappo"], "paper-8", 0, env_steps, run_dir, sets, cfgs)

    assert plan_run(run_dir, tc()) == ("train", None)  # nothing there yet
    train(tc(), progress=False)
    assert plan_run(run_dir, tc()) == ("reuse", None)
    assert plan_run(run_dir, tc(80), extend=True) == ("extend", 40)
    with pytest.raises(ValueError, match="finished run .*different config .*total_env_steps.*--extend"):
        plan_run(run_dir, tc(80))
    (run_dir / "policy.pt").unlink()  # an unfinished run with its checkpoint
    assert plan_run(run_dir, tc(), extend=True) == ("resume", None)
    assert plan_run(run_dir, tc(40, "train.lr=0.01")) == ("train", None)  # compare: a stale cell starts again
    with pytest.raises(ValueError, match="unfinished run .*different config .*train.lr"):  # the ablation: refused
        plan_run(run_dir, tc(40, "train.lr=0.01"), refuse_stale_checkpoint=True)


def test_ablation_extend_continues_a_finished_run_as_if_trained_with_the_larger_budget(tmp_path, tiny_train):
    import yaml

    from marl_vaa.experiments import ablation
    from marl_vaa.experiments.runs import run_finished

    tiny_train["checkpoint_every"] = 3  # the final checkpoint, written at the end, is the one extended from
    cfgs = _tiny_configs(tmp_path, tiny_train)
    logs = []

    def small_eval(policy, env_config, episodes, **kw):
        return ablation.evaluate_policy(policy, env_config=env_config.replace(max_cycles=6), episodes=episodes, **kw)

    kw = dict(preset="paper-8", variants=["mappo"], seeds=[0], episodes=1, references=(), configs=cfgs,
              log=logs.append, evaluate=small_eval)
    run = "runs/mappo-paper-8-s0"
    ablation.run_ablation(env_steps=40, out=tmp_path / "ext", **kw)
    with pytest.raises(ValueError, match="different config"):  # not without being asked
        ablation.run_ablation(env_steps=80, out=tmp_path / "ext", **kw)
    with pytest.raises(ValueError, match="not smaller"):
        ablation.run_ablation(env_steps=20, out=tmp_path / "ext", extend=True, **kw)
    extended = ablation.run_ablation(env_steps=80, out=tmp_path / "ext", extend=True, **kw)
    assert any("extending from 40 to 80" in line for line in logs)
    fresh = ablation.run_ablation(env_steps=80, out=tmp_path / "fresh", **kw)

    def curve(out):
        rows = (out / run / "progress.csv").read_text().splitlines()
        cols = rows[0].split(",")
        keep = [i for i, c in enumerate(cols) if c not in ("wall_time_s", "SPS")]
        return [[r.split(",")[i] for i in keep] for r in rows]

    assert len(curve(tmp_path / "ext")) == 1 + 4 and curve(tmp_path / "ext") == curve(tmp_path / "fresh")
    a, b = (torch.load(o / run / "policy.pt", weights_only=False) for o in (tmp_path / "ext", tmp_path / "fresh"))
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in b["state_dict"])
    e, f = extended["variants"]["mappo"]["seeds"][0], fresh["variants"]["mappo"]["seeds"][0]  # re-evaluated
    assert [e[k] for k in ("D_dB", "M_dB", "reward")] == [f[k] for k in ("D_dB", "M_dB", "reward")]
    assert extended["variants"]["mappo"]["train"][0]["env_steps"] == 80

    # an extension killed before its budget leaves the old finished policy beside a config asking for more
    cfg_path = tmp_path / "fresh" / run / "config.yaml"
    saved = yaml.safe_load(cfg_path.read_text())
    saved["train"]["total_env_steps"] = 120
    cfg_path.write_text(yaml.safe_dump(saved))
    assert not run_finished(tmp_path / "fresh" / run)

    with pytest.raises(ValueError, match="depends on the budget"):  # a step size falling to 0 at the budget
        lin = {**kw, "sets": ("train.lr_schedule=linear",)}
        ablation.run_ablation(env_steps=20, out=tmp_path / "lin", **lin)
        ablation.run_ablation(env_steps=40, out=tmp_path / "lin", extend=True, **lin)


def test_ablation_evaluation_cache_predates_later_env_fields():
    from marl_vaa.config import EnvConfig
    from marl_vaa.experiments.ablation import _same_key

    key = {"policy": "p.pt", "episodes": 4, "seed": 1, "env": json.loads(json.dumps(EnvConfig().to_dict())),
           "env_steps": 10}
    older = {**key, "env": {k: v for k, v in key["env"].items() if k != "agent_reward"}}  # written before the field
    assert _same_key(key, key) and _same_key(older, key)
    changed = {**key, "env": {**key["env"], "agent_reward": "difference"}}
    assert not _same_key(older, changed) and not _same_key({**key, "episodes": 5}, key) and not _same_key(None, key)


def _slow_counted_evaluate(policy, env_config, episodes, **kw):
    """A stand-in evaluation that takes 0.3 s and appends one line per call to $COUNT_FILE."""
    import os
    import time

    with open(os.environ["COUNT_FILE"], "a") as f:
        f.write("call\n")
    time.sleep(0.3)
    return {"summary": {"D_dB": 1.0, "M_dB": 2.0, "reward": -1.0}}


def _cached_in_child(path, queue):
    from marl_vaa.config import EnvConfig
    from marl_vaa.experiments.ablation import _evaluate_cached

    queue.put(_evaluate_cached("phase_rule", "phase_rule", EnvConfig(), 2, path, lambda s: None, _slow_counted_evaluate))


def test_processes_sharing_an_ablation_folder_evaluate_a_reference_once(tmp_path, monkeypatch):
    """Per-seed ablation processes started together on one --out: the reference's evaluation is computed by one of
    them while the others wait on its lock, then read its cached result (without the lock each would evaluate)."""
    import multiprocessing as mp

    monkeypatch.setenv("COUNT_FILE", str(tmp_path / "count.txt"))
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_cached_in_child, args=(tmp_path / "evals" / "phase_rule-paper-8.json", queue))
             for _ in range(3)]
    for p in procs:
        p.start()
    got = [queue.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert all(p.exitcode == 0 for p in procs)
    assert got == [{"D_dB": 1.0, "M_dB": 2.0, "reward": -1.0}] * 3
    assert (tmp_path / "count.txt").read_text().splitlines() == ["call"]


def test_ablation_cli_errors_are_one_line(capsys):
    from marl_vaa.experiments import ablation

    for argv, msg in ((["--variants", "nope"], "unknown variant(s) ['nope']"), (["--seeds", "a"], "--seeds must be"),
                      (["--references", "kalman"], "unknown reference policy")):
        with pytest.raises(SystemExit) as e:
            ablation.main(argv + ["--out", "/nonexistent/never-written"])
        assert str(e.value).startswith("ablation: ") and msg in str(e.value) and "\n" not in str(e.value)


def test_ablation_help_lists_every_variant_and_default(capsys):
    from marl_vaa.experiments import ablation

    with pytest.raises(SystemExit):
        ablation.main(["--help"])
    out = capsys.readouterr().out
    assert "``" not in out and ":data:" not in out, "help must be plain text"
    text = "".join(out.split())  # argparse wraps lines (also at hyphens)
    assert all(v in text for v in ablation.VARIANTS) and "default:realistic-8" in text and "default:0,1,2" in text


@pytest.mark.parametrize("preset", ["paper-8", "realistic-16"])
def test_every_ablation_variant_is_a_valid_config(tmp_path, preset):
    from marl_vaa.experiments import ablation

    for v in ablation.VARIANTS.values():
        tc = ablation.variant_config(v, preset, 0, 1600, tmp_path / v.name)
        assert tc.ppo_config().total_env_steps == 1600 and tc.seed == 0


def test_parallel_actor_acts_in_the_pettingzoo_env_as_the_evaluation_does(tmp_path, tiny_train):
    """A saved policy stepped through ParallelActor in parallel_env scores the same D per step as
    evaluate_policy on the same episode (one env, same seed); a discrete-action env is refused."""
    import numpy as np

    import marl_vaa
    from marl_vaa.algos.policies import ParallelActor, load_policy, make_policy
    from marl_vaa.evaluate import evaluate_policy
    from marl_vaa.train import load_train_config, train

    tc = load_train_config(data={**tiny_train, "run_dir": str(tmp_path / "run")})
    path = train(tc, progress=False)
    cfg = tc.env_config().replace(info_oracle=False)
    for policy in (load_policy(path), make_policy("phase_rule")):
        env = marl_vaa.parallel_env(cfg)
        actor = ParallelActor(policy, env)
        obs, _ = env.reset(seed=5)
        actor.reset()
        d = []
        while env.agents:
            acts = actor(obs)
            assert set(acts) == set(env.possible_agents) and all(a.shape == (1,) and a.dtype == np.float32
                                                                  for a in acts.values())
            obs, _, _, _, infos = env.step(acts)
            d.append(infos["uav_0"]["D_dB"])
        steps = evaluate_policy(policy, cfg, episodes=1, seed=5, refined_episodes=0)["steps"]
        assert np.allclose(d, [s["D_dB"] for s in steps], atol=1e-4)
        # the same episode again without actor.reset(): its first step restarts the policy's memory
        obs, _ = env.reset(seed=5)
        again = []
        while env.agents:
            obs, _, _, _, infos = env.step(actor(obs))
            again.append(infos["uav_0"]["D_dB"])
        assert again == d
    with pytest.raises(ValueError, match="continuous action mode"):
        ParallelActor(make_policy("static"), marl_vaa.parallel_env(cfg.replace(action_mode="discrete")))
    with pytest.raises(ValueError, match=r"parallel env, got the AEC env OrderEnforcingWrapper, which is stepped one"):
        ParallelActor(make_policy("static"), marl_vaa.env(cfg))
    with pytest.raises(ValueError, match=r"parallel env \(marl_vaa.parallel_env\(...\), with its .core.* got "
                                         r"SwarmVectorEnv"):
        ParallelActor(make_policy("static"), marl_vaa.SwarmVectorEnv(cfg, num_envs=1))


def test_parallel_actor_refuses_a_policy_for_another_swarm_and_load_policy_reads_a_run_directory(tmp_path, tiny_train):
    from marl_vaa.algos.policies import ParallelActor
    from marl_vaa.train import load_train_config, train

    path = train(load_train_config(data={**tiny_train, "run_dir": str(tmp_path / "run")}), progress=False)
    policy = load_policy(tmp_path / "run")  # the run directory's policy.pt
    assert policy.meta["env_steps"] == load_policy(path).meta["env_steps"]
    with pytest.raises(ValueError, match="was trained for 8 UAVs / obs_dim 10, scenario has 16 UAVs"):
        ParallelActor(policy, marl_vaa.parallel_env(preset="paper-16"))
    (tmp_path / "run" / "sb3_ppo.zip").write_bytes(b"PK")  # an SB3 run's model archive beside its policy.pt
    with pytest.raises(ValueError, match=r"sb3_ppo.zip is the Stable-Baselines3 model of its run .* pass it or the "
                                         r"run directory"):
        load_policy(tmp_path / "run" / "sb3_ppo.zip")


def test_references_read_the_base_env_whatever_the_train_sets(tmp_path):
    """The references' scenario takes the env sets and leaves the train sets to the variants: a train set valid
    only for some variants (aux_phasor_until needs aux_phasor > 0, which the plain recipe lacks) does not stop it,
    and the env it gives is the one without train sets."""
    from marl_vaa.experiments import ablation

    env = ablation.reference_env("realistic-8", 1000, tmp_path, ("train.aux_phasor_until=200", "env.wind_speed=7.0"))
    assert env == ablation.reference_env("realistic-8", 1000, tmp_path, ("env.wind_speed=7.0",))
    assert env.wind_speed == 7.0
    with pytest.raises(ValueError, match="aux_phasor_until"):  # the variant itself still validates the set
        ablation.variant_config(ablation.VARIANTS["mappo"], "realistic-8", 0, 1000, tmp_path / "r",
                                ("train.aux_phasor_until=200",))
