"""Reference policies, the policy file format, and the Stable-Baselines3 baselines (smoke runs)."""
import warnings

import numpy as np
import pytest
import torch

from marl_vaa import SwarmVectorEnv, load_env_config
from marl_vaa.algos import ActorCritic, RecurrentPolicy, load_policy, make_policy, save_policy
from marl_vaa.algos.policies import POLICY_NAMES, PhaseRulePolicy, true_reward

torch.set_num_threads(1)  # tiny tensors: extra threads only fight over the shared cores
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

FAST_GRAD = dict(iters=12)  # gradient_oracle kept short in tests
#: a wall-time cap these smoke runs never reach, so each stops at its env-step budget on a busy machine too
NO_CAP = 3600.0


def _cfg(**kw):
    base = dict(motion="hold", wind="dryden", wind_params={"intensity": "moderate"}, max_cycles=20)
    base.update(kw)
    return load_env_config("paper-8", **base)


def _policy(name):
    return make_policy(name, **(FAST_GRAD if name == "gradient_oracle" else {}))


def _rollout(policy, cfg, n_envs=2, steps=None, seed=1):
    """The evaluation loop of the interface; returns per-step infos, weights and the last truncation flags."""
    venv = SwarmVectorEnv(cfg, num_envs=n_envs, seed=0)
    obs, state, info = venv.reset(seed=seed)
    policy.reset(n_envs)
    starts = torch.ones(n_envs)
    infos, weights, positions = [], [], []
    for _ in range(steps or cfg.max_cycles):
        positions.append(venv.core.positions.clone())
        w = policy.act(obs, state, venv.core, starts)
        weights.append(w)
        obs, state, r, term, trunc, info = venv.step(w)
        info["reward"] = r
        infos.append(info)
        starts = (term | trunc).float()
    return infos, weights, positions, trunc


# ---------------------------------------------------------------------- reference policies
@pytest.mark.parametrize("name", list(POLICY_NAMES))
def test_reference_policy_runs_an_episode(name):
    cfg = load_env_config("paper-8", max_cycles=4)
    pol = _policy(name)
    assert pol.name == name and isinstance(pol.decentralised, bool)
    infos, weights, _, trunc = _rollout(pol, cfg)
    assert trunc.all()  # the episode ended at max_cycles
    for w in weights:
        assert w.shape == (2, 8) and w.dtype == torch.float32
        assert bool(((w >= 0) & (w <= 1)).all()) and bool(torch.isfinite(w).all())
    assert all(torch.isfinite(i["D_dB"]).all() for i in infos)


def test_policy_ordering_under_turbulence():
    """hold + moderate Dryden, 20 steps: oracle >= every policy each step (D, 1e-3 dB), and on average
    oracle >= phase_rule >= static."""
    cfg = _cfg()
    runs = {name: _rollout(_policy(name), cfg, n_envs=4) for name in POLICY_NAMES}
    ref_pos = runs["static"][2]
    for name, (_, _, pos, _) in runs.items():  # the flight does not depend on the weights: same trajectory
        for a, b in zip(pos, ref_pos):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
    D = {name: torch.stack([i["D_dB"] for i in infos]) for name, (infos, *_) in runs.items()}  # [T, B]
    oracle_info = torch.stack([i["oracle_D_dB"] for i in runs["static"][0]])
    torch.testing.assert_close(D["oracle"], oracle_info, rtol=0, atol=1e-4)  # oracle's D is the info's oracle_D_dB
    for name in POLICY_NAMES:
        assert bool((D["oracle"] >= D[name] - 1e-3).all()), name
    mean = {k: float(v.mean()) for k, v in D.items()}
    assert mean["oracle"] >= mean["phase_rule"] >= mean["static"], mean
    assert mean["oracle"] - mean["static"] > 1.0, mean  # turbulence really breaks the static beam


def test_phase_rule_is_decentralised():
    """UAV i's weight depends only on its own estimate (and the shared phase centre): moving two other
    UAVs' estimates by +d / -d (centroid unchanged) leaves it unchanged."""
    cfg = _cfg(position_noise=0.01)
    venv = SwarmVectorEnv(cfg, num_envs=3, seed=0)
    obs, state, _ = venv.reset(seed=2)
    for _ in range(3):
        obs, state, *_ = venv.step(venv.core.init_weights)
    core, pol = venv.core, PhaseRulePolicy()
    w = pol.act(obs, state, core, torch.zeros(3))
    torch.testing.assert_close(w, torch.cos(core.phase_offsets(core.estimates)).clamp_min(0.0))
    d = torch.tensor([0.013, -0.021, 0.017])
    core.estimates[:, 0] += d
    core.estimates[:, 1] -= d
    w2 = pol.act(core.observe(), core.state(), core, torch.zeros(3))
    torch.testing.assert_close(w2[:, 2:], w[:, 2:], rtol=0, atol=1e-5)
    assert not torch.allclose(w2[:, :2], w[:, :2], atol=1e-3)
    # observation="paper" has no phase features: the rule computes the same delta_hat from the core
    pv = SwarmVectorEnv(load_env_config(cfg, observation="paper"), num_envs=3, seed=0)
    pv.reset(seed=2)
    for _ in range(3):
        pv.step(pv.core.init_weights)
    torch.testing.assert_close(pv.core.estimates[:, 2:], core.estimates[:, 2:], rtol=0, atol=0)  # same flight
    w3 = pol.act(pv.core.observe(), pv.core.state(), pv.core, torch.zeros(3))
    torch.testing.assert_close(w3, w)


@pytest.mark.parametrize("reward", ["ratio", "db"])
def test_gradient_oracle_reward_at_least_oracle(reward):
    cfg = _cfg(reward=reward, max_cycles=8)
    oracle = make_policy("oracle")
    venv = SwarmVectorEnv(cfg, num_envs=3, seed=0)
    obs, state, _ = venv.reset(seed=4)
    pol = _policy("gradient_oracle")
    pol.reset(3)
    gains = []
    for _ in range(8):
        core = venv.core
        w = pol.act(obs, state, core, torch.zeros(3))
        r_grad = true_reward(core, w)
        r_orc = true_reward(core, oracle.act(obs, state, core, torch.zeros(3)))
        assert bool((r_grad >= r_orc).all()), (r_grad, r_orc)
        gains.append(r_grad - r_orc)
        obs, state, r, _, _, info = venv.step(w)
        torch.testing.assert_close(r, r_grad)  # true_reward is the step reward
    assert float(torch.stack(gains).mean()) > 0  # the optimiser does improve on the D optimum


def test_make_policy_errors(tmp_path):
    with pytest.raises(ValueError, match="allowed: static, phase_rule, oracle, gradient_oracle"):
        make_policy("greedy")
    with pytest.raises(ValueError, match="no such file"):
        make_policy(str(tmp_path / "missing.pt"))
    bad = tmp_path / "bad.pt"
    torch.save({"kind": "nope"}, bad)
    with pytest.raises(ValueError, match="not a policy file"):
        load_policy(bad)


# ---------------------------------------------------------------------- policy files
@pytest.mark.parametrize("wiring", ["mappo", "ppo_la"])
def test_recurrent_policy_save_load_roundtrip(tmp_path, wiring):
    cfg = load_env_config("paper-8", max_cycles=6)
    venv = SwarmVectorEnv(cfg, num_envs=2, seed=0)
    torch.manual_seed(0)
    net = ActorCritic(wiring, 8, venv.obs_dim, venv.state_dim, hidden=16)
    for p in net.parameters():  # move off the near-uniform initial head so actions vary
        p.data.add_(0.3 * torch.randn_like(p))
    path = save_policy(net, tmp_path / "policy.pt", meta={"algo": wiring, "env": cfg.to_dict(), "steps": np.int64(3)})
    assert not [p for p in tmp_path.iterdir() if p.name != "policy.pt"]  # no temporary file left
    original = RecurrentPolicy(net)
    loaded = make_policy(str(path))
    assert isinstance(loaded, RecurrentPolicy) and loaded.name == wiring
    assert loaded.decentralised == (wiring == "mappo") and loaded.meta["steps"] == 3
    _, w_orig, _, _ = _rollout(original, cfg, steps=8)  # crosses an episode boundary (hidden-state reset)
    _, w_load, _, _ = _rollout(loaded, cfg, steps=8)
    for x, y in zip(w_orig, w_load):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    assert not torch.allclose(w_orig[0], w_orig[3])  # the actions are not trivially constant
    save_policy(loaded, tmp_path / "again.pt", meta={})  # a RecurrentPolicy saves too
    _, w_again, _, _ = _rollout(load_policy(tmp_path / "again.pt"), cfg, steps=3)
    torch.testing.assert_close(w_again[2], w_orig[2], rtol=0, atol=0)


# ---------------------------------------------------------------------- SB3
sb3 = pytest.importorskip("stable_baselines3")
from marl_vaa.algos.sb3_baselines import SB3_ALGOS, CentralisedVecEnv, SB3Policy, train_sb3  # noqa: E402


def test_centralised_vec_env_basics():
    cfg = load_env_config("paper-8", max_cycles=5, info_oracle=False)
    env = CentralisedVecEnv(cfg, num_envs=3, seed=7)
    S, N = env.venv.state_dim, 8
    assert env.num_envs == 3 and env.observation_space.shape == (S,) and env.action_space.shape == (N,)
    obs = env.reset()
    assert obs.shape == (3, S) and obs.dtype == np.float32
    np.testing.assert_array_equal(obs, CentralisedVecEnv(cfg, num_envs=3, seed=7).reset())  # seeded
    for t in range(5):
        obs, rew, dones, infos = env.step(np.full((3, N), 0.7, np.float32))
        assert obs.shape == (3, S) and rew.shape == (3,) and rew.dtype == np.float32 and len(infos) == 3
        assert all(isinstance(i["D_dB"], float) and isinstance(i["M_dB"], float) for i in infos)
        assert "oracle_D_dB" not in infos[0]
        if t < 4:
            assert not dones.any() and "terminal_observation" not in infos[0]
    assert dones.all()  # exactly at max_cycles
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term = info["terminal_observation"]
        assert isinstance(term, np.ndarray) and term.shape == (S,) and term.dtype == np.float32
        assert term[-1] == pytest.approx(1.0)  # time fraction: the last state of the episode ...
        assert obs[i, -1] == 0.0  # ... while the returned observation is already the reset one
        assert not np.array_equal(term, obs[i])
    assert env.get_attr("num_envs") == [3, 3, 3] and env.get_attr("render_mode", [0]) == [None]
    assert env.env_is_wrapped(object) == [False] * 3 and env.has_attr("core") and not env.has_attr("nope")
    env.set_attr("custom_flag", 5)
    assert env.get_attr("custom_flag", indices=1) == [5]
    assert env.env_method("reset", seed=7, indices=[0])[0][1].shape == (3, S)
    env.seed(11)
    a = env.reset()
    env.seed(11)
    np.testing.assert_array_equal(a, env.reset())
    disc = CentralisedVecEnv(load_env_config(cfg, action_mode="discrete"), num_envs=2)
    assert list(disc.action_space.nvec) == [11] * N
    disc.reset()
    disc.step(np.full((2, N), 10))
    env.close()


def test_supersuit_dqn_env_is_seeded():
    from marl_vaa.algos.sb3_baselines import _build_env

    cfg = load_env_config("paper-8", max_cycles=5, info_oracle=False, action_mode="discrete")
    env, slots = _build_env("dqn", cfg, num_envs=2, seed=0)
    assert slots == 8 and env.num_envs == 16
    env.seed(3)
    obs = env.reset()
    assert not np.array_equal(obs[:8], obs[8:])  # copies get seed + i, not identical swarms
    env.seed(3)
    np.testing.assert_array_equal(obs, env.reset())


SMOKE_HP = {
    "ppo": dict(n_steps=16, batch_size=64, n_epochs=2),  # 4 envs x 16 steps: 4 updates in 256 steps
    "sac": dict(learning_starts=64, batch_size=32),
    "ddpg": dict(learning_starts=64, batch_size=32),
    "dqn": dict(learning_starts=256, batch_size=32, train_freq=4),  # 256 agent-slot transitions = 32 swarm steps
}


@pytest.mark.parametrize("algo", SB3_ALGOS)
def test_sb3_smoke_train_load_evaluate(tmp_path, algo):
    cfg = load_env_config("paper-8", motion="hold", wind="dryden", wind_params={"intensity": "moderate"},
                          max_cycles=16, info_oracle=False, reward="db")
    path = train_sb3(algo, cfg, num_envs=4, total_env_steps=256, seed=0, run_dir=tmp_path / algo,
                     hyperparams=SMOKE_HP[algo], max_wall_time_s=NO_CAP, tb_log=True)
    assert path.name == "policy.pt" and (tmp_path / algo / f"sb3_{algo}.zip").is_file()
    assert any((tmp_path / algo / "tb").rglob("events.out.tfevents*"))
    assert not list((tmp_path / algo).glob("*.tmp"))
    pol = load_policy(path)
    assert isinstance(pol, SB3Policy) and pol.name == f"sb3_{algo}" and pol.decentralised == (algo == "dqn")
    assert pol.meta["env_steps"] == 256 and pol.meta["algo"] == algo and pol.meta["finished"]
    assert pol.model.num_timesteps == 256 * (8 if algo == "dqn" else 1)
    eval_cfg = load_env_config(cfg, action_mode="continuous")  # policies output weights in [0, 1]
    infos, weights, _, trunc = _rollout(pol, eval_cfg)
    assert trunc.all()
    for w in weights:
        assert w.shape == (2, 8) and bool(((w >= 0) & (w <= 1)).all())
    if algo == "dqn":  # levels k / (n_levels - 1)
        levels = torch.stack(weights) * 10
        torch.testing.assert_close(levels, levels.round(), rtol=0, atol=1e-5)
    again = make_policy(str(path))
    torch.testing.assert_close(_rollout(again, eval_cfg, steps=3)[1][2], weights[2], rtol=0, atol=0)


def test_sb3_errors(tmp_path):
    cfg = load_env_config("paper-8", max_cycles=8)
    with pytest.raises(ValueError, match="unknown SB3 algorithm 'td3'; allowed: ppo, ddpg, sac, dqn"):
        train_sb3("td3", cfg, num_envs=2, total_env_steps=16, seed=0, run_dir=tmp_path, hyperparams={},
                  max_wall_time_s=10, tb_log=False)
    with pytest.raises(ValueError, match=r"unknown sb3 ppo hyperparameter\(s\) \['learning_rat', 'nsteps'\]"):
        train_sb3("ppo", cfg, num_envs=2, total_env_steps=16, seed=0, run_dir=tmp_path,
                  hyperparams={"nsteps": 8, "learning_rat": 1e-3, "gamma": 0.9}, max_wall_time_s=10, tb_log=False)
    with pytest.raises(ValueError, match="needs action_mode='continuous'"):
        train_sb3("sac", load_env_config(cfg, action_mode="discrete"), num_envs=2, total_env_steps=16, seed=0,
                  run_dir=tmp_path, hyperparams={}, max_wall_time_s=10, tb_log=False)
    assert not list(tmp_path.iterdir())  # nothing written before validation passes


def test_wall_time_cap(tmp_path):
    cfg = load_env_config("paper-8", max_cycles=8, info_oracle=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = train_sb3("sac", cfg, num_envs=2, total_env_steps=10**6, seed=0, run_dir=tmp_path,
                         hyperparams={"learning_starts": 10**6, "buffer_size": 1000}, max_wall_time_s=0.5, tb_log=False)
    meta = load_policy(path).meta
    assert meta["stopped_by"] == "wall_time" and meta["env_steps"] < 10**6 and meta["wall_time_s"] < 20


def test_retarget_runs_the_shared_mappo_actor_on_another_swarm_size():
    from marl_vaa.algos import retarget

    torch.manual_seed(0)
    obs_dim = 9
    net8 = ActorCritic("mappo", n_agents=8, obs_dim=obs_dim, state_dim=40, hidden=16)
    pol8 = RecurrentPolicy(net8)
    pol16 = retarget(pol8, 16)
    assert pol16.net.n_agents == 16 and pol8.net.n_agents == 8  # a copy: the original is untouched
    obs16 = torch.randn(3, 16, obs_dim)
    starts = torch.ones(3)
    w16 = pol16.act(obs16, torch.zeros(3, 1), None, starts)
    w8 = pol8.act(obs16[:, 8:], torch.zeros(3, 1), None, starts)
    assert w16.shape == (3, 16) and torch.allclose(w16[:, 8:], w8, atol=1e-6)  # each UAV acts on its own obs
    with pytest.raises(ValueError, match="only a MAPPO policy"):
        retarget(RecurrentPolicy(ActorCritic("ppo_la", n_agents=8, obs_dim=obs_dim, state_dim=40, hidden=16)), 16)
    with pytest.raises(ValueError, match="n_uavs must be >= 1"):
        retarget(pol8, 0)


def test_sb3_training_without_tensorboard_leaves_nothing_in_the_temp_directory(tmp_path, monkeypatch):
    import tempfile

    import torch._dynamo  # noqa: F401  torch's first optimizer imports it, which makes its compiler cache folder in
    # the temp directory: imported before the redirect, so the test passes alone as in the whole suite
    from marl_vaa.algos.sb3_baselines import train_sb3

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    cfg = load_env_config("paper-8", wind="dryden", max_cycles=16, info_oracle=False)
    train_sb3("sac", cfg, num_envs=2, total_env_steps=64, seed=0, run_dir=tmp_path / "run",
              hyperparams=SMOKE_HP["sac"], max_wall_time_s=NO_CAP, tb_log=False)
    assert (tmp_path / "run" / "policy.pt").is_file()
    assert list(tmp.iterdir()) == []


def test_sb3_training_shows_a_progress_bar_over_its_env_step_budget(tmp_path, capsys):
    from marl_vaa.algos.sb3_baselines import train_sb3

    cfg = load_env_config("paper-8", wind="dryden", max_cycles=16, info_oracle=False)
    train_sb3("sac", cfg, num_envs=2, total_env_steps=64, seed=0, run_dir=tmp_path, hyperparams=SMOKE_HP["sac"],
              max_wall_time_s=NO_CAP, tb_log=False, progress=True)
    err = capsys.readouterr().err
    assert "sac 8 UAVs" in err and "/64" in err and "env-step" in err


def test_sb3_ppo_progress_rows_carry_the_updates_entropy_and_kl(tmp_path):
    """SB3 PPO's learning-curve rows hold the last update's entropy and approximate KL (as the recurrent
    trainer's do); an algorithm that records neither (DDPG) writes no such columns."""
    from marl_vaa.runio import read_progress

    cfg = load_env_config("paper-8", motion="hold", wind="dryden", wind_params={"intensity": "moderate"},
                          max_cycles=16, info_oracle=False, reward="db")
    train_sb3("ppo", cfg, num_envs=4, total_env_steps=4096, seed=0, run_dir=tmp_path / "ppo",
              hyperparams=SMOKE_HP["ppo"], max_wall_time_s=NO_CAP, tb_log=False)
    rows = read_progress(tmp_path / "ppo")
    assert len(rows) == 2 and all(np.isfinite(r["entropy"]) and r["approx_kl"] >= 0 for r in rows)
    assert rows[0]["entropy"] != rows[1]["entropy"]  # each row reads the update before it, not a constant
    train_sb3("ddpg", cfg, num_envs=4, total_env_steps=2048, seed=0, run_dir=tmp_path / "ddpg",
              hyperparams=SMOKE_HP["ddpg"], max_wall_time_s=NO_CAP, tb_log=False)
    assert not {"entropy", "approx_kl"} & set(read_progress(tmp_path / "ddpg")[0])
    # every row: the share of the UAVs its actions switched off in training
    assert all(0.0 <= r["off_fraction"] <= 1.0 for r in rows + read_progress(tmp_path / "ddpg"))


def test_sb3_off_fraction_reads_the_actions_as_the_env_applies_them():
    """Box actions are clipped to [0, 1] (below 0: off), discrete levels are level / (n_levels - 1)."""
    from marl_vaa.algos.sb3_baselines import _CapCallback

    box = _CapCallback(100, 60.0, 1)
    box.locals = {"clipped_actions": np.array([[-0.3, 0.0, 0.005, 0.5], [1.2, 0.02, -1.0, 0.009]])}
    assert box._off_fraction() == pytest.approx(5 / 8)
    box.locals = {"actions": np.array([[0.5, 0.5]])}  # the off-policy learners' key
    assert box._off_fraction() == 0.0
    box.locals = {}
    assert box._off_fraction() is None
    levels = _CapCallback(100, 60.0, 8, n_levels=11)
    levels.locals = {"actions": np.array([0, 1, 10, 0, 5, 0, 0, 3])}
    assert levels._off_fraction() == pytest.approx(4 / 8)


def test_an_sb3_run_whose_actions_switch_the_swarm_off_is_warned_about(tmp_path, monkeypatch, capsys):
    import marl_vaa.algos.sb3_baselines as sb3
    from marl_vaa.runio import write_csv
    from marl_vaa.train import load_train_config, train

    def fake_train_sb3(algo, cfg, run_dir, **kw):  # the rows a nearly silent run writes
        write_csv(run_dir / "progress.csv", [{"env_steps": 2000, "off_fraction": 0.5},
                                             {"env_steps": 4000, "off_fraction": 0.93}])
        torch.save({"meta": {"env_steps": 4000, "stopped_by": "env_steps"}}, run_dir / "policy.pt")
        return run_dir / "policy.pt"

    monkeypatch.setattr(sb3, "train_sb3", fake_train_sb3)
    train(load_train_config("configs/ppo-paper-8.yaml", sets=[f"run_dir={tmp_path / 'r'}"]), progress=False)
    out = capsys.readouterr().out
    assert "ppo: warning: by 4,000 env steps its actions in training switch off 93% of the UAVs" in out
