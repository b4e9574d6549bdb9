"""The environment faces over SwarmCore: PettingZoo (parallel + AEC), Gymnasium, the vector env.

Most tests switch the amplitude oracle off (``info_oracle=False``): it is the expensive part of a
step and is only needed where a test looks at ``oracle_D_dB``.
"""
import functools
import math
import types

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test

import marl_vaa
from marl_vaa import SwarmCore, SwarmVectorEnv, load_env_config
from marl_vaa.core import LOCAL_FEATURES, PAPER_FEATURES, WIND_FEATURES

torch.set_num_threads(1)  # tiny tensors: extra threads only fight over the shared cores
pytestmark = pytest.mark.filterwarnings("ignore:.*infinity:UserWarning", "ignore:.*too (low|high):UserWarning",
                                        "ignore:.*render\\(\\) called without render_mode:UserWarning")

FAST = dict(info_oracle=False)
N_LOCAL, N_WIND = len(LOCAL_FEATURES), len(WIND_FEATURES)
COL = {name: i for i, name in enumerate(LOCAL_FEATURES)}


def uniform_actions(env, rng):
    return {a: rng.uniform(0.0, 1.0, size=(1,)).astype(np.float32) for a in env.agents}


def const_actions(env, w):
    return {a: np.asarray([w[i]], dtype=np.float32) for i, a in enumerate(env.possible_agents) if a in env.agents}


# ============================================================================ PettingZoo API
def test_parallel_api_test():
    # max_cycles < num_cycles so that the test also walks through the truncation
    parallel_api_test(marl_vaa.parallel_env(max_cycles=10, **FAST), num_cycles=30)


def test_parallel_api_test_mixed_motion_swarm_frame():
    parallel_api_test(marl_vaa.parallel_env(max_cycles=10, motion="mixed", displacement_frame="swarm",
                                            observe_velocity=True, **FAST), num_cycles=30)


def test_parallel_and_aec_api_tests_with_difference_rewards():
    kw = dict(max_cycles=10, reward="db", agent_reward="difference", **FAST)
    parallel_api_test(marl_vaa.parallel_env(**kw), num_cycles=30)
    api_test(marl_vaa.env(**kw), num_cycles=30)


def test_parallel_and_aec_api_tests_with_filter_features():
    kw = dict(max_cycles=10, observe_filter=True, position_noise=0.02, velocity_noise=0.05, **FAST)
    parallel_api_test(marl_vaa.parallel_env(**kw), num_cycles=30)
    api_test(marl_vaa.env(**kw), num_cycles=30)


def test_parallel_api_test_discrete_paper_obs():
    env = marl_vaa.parallel_env(max_cycles=8, action_mode="discrete", observation="paper", agent_id=True, **FAST)
    parallel_api_test(env, num_cycles=20)


def test_aec_api_test():
    api_test(marl_vaa.env(max_cycles=10, **FAST), num_cycles=30)


def test_aec_api_test_discrete():
    api_test(marl_vaa.env(max_cycles=6, action_mode="discrete", **FAST), num_cycles=15)


def test_render_test_rgb_array():
    # render_test first builds env_fn(render_mode="human") only to read the metadata; the env
    # offers rgb_array only (and rejects "human"), so map that probe to no render mode.
    def env_fn(render_mode=None):
        return marl_vaa.env(render_mode=None if render_mode == "human" else render_mode, max_cycles=10, **FAST)

    render_test(env_fn)
    with pytest.raises(ValueError, match="render_mode"):
        marl_vaa.parallel_env(render_mode="human")


def test_render_frame_is_uint8_hxwx3():
    env = marl_vaa.parallel_env(render_mode="rgb_array", max_cycles=5, **FAST)
    env.reset(seed=0)
    env.step(uniform_actions(env, np.random.default_rng(0)))
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 50 and frame.shape[1] > 50
    assert frame.std() > 0  # not a blank image
    assert marl_vaa.parallel_env(**FAST).render() is None  # no render mode: nothing


def test_max_cycles_test():
    mod = types.SimpleNamespace(parallel_env=functools.partial(marl_vaa.parallel_env, **FAST),
                                env=functools.partial(marl_vaa.env, **FAST))
    max_cycles_test(mod)


@pytest.mark.parametrize("observation, per_uav", [("local", N_LOCAL), ("paper", len(PAPER_FEATURES))])
@pytest.mark.parametrize("agent_id", [False, True])
def test_state_shape_matches_state_space(observation, per_uav, agent_id):
    env = marl_vaa.parallel_env(preset="paper-8", observation=observation, agent_id=agent_id, **FAST)
    obs, _ = env.reset(seed=1)
    n = 8
    # global state: N x per-UAV features (never the agent id), the shared wind, D/10, M/10, t/T
    assert env.state_space.shape == (n * per_uav + N_WIND + 3,)
    assert env.state().shape == env.state_space.shape and env.state().dtype == np.float32
    obs, *_ = env.step(uniform_actions(env, np.random.default_rng(0)))
    assert env.state().shape == env.state_space.shape
    for a in env.agents:
        assert env.observation_space(a).shape == obs[a].shape and obs[a].dtype == np.float32
        assert env.observation_space(a).contains(obs[a])


def test_global_state_layout():
    """state = [row_0 .. row_{N-1} (own features), wind (3), D_dB/10, M_dB/10, steps/max_cycles]."""
    env = marl_vaa.parallel_env(preset="paper-8", max_cycles=20, agent_id=True, **FAST)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, _, _, _, infos = env.step(uniform_actions(env, rng))
    s = env.state()
    rows = np.stack([obs[a] for a in env.possible_agents])  # [N, 7 + 3 + N]
    np.testing.assert_array_equal(s[: 8 * N_LOCAL], rows[:, :N_LOCAL].reshape(-1))
    np.testing.assert_array_equal(s[8 * N_LOCAL: 8 * N_LOCAL + N_WIND], rows[0, N_LOCAL: N_LOCAL + N_WIND])
    info = infos["uav_0"]
    np.testing.assert_allclose(s[-3:], [info["D_dB"] / 10, info["M_dB"] / 10, 3 / 20], rtol=1e-6)


def test_agent_id_adds_one_hot_of_size_n():
    for preset, n in (("paper-8", 8), ("paper-16", 16)):
        plain = marl_vaa.parallel_env(preset=preset, **FAST)
        ided = marl_vaa.parallel_env(preset=preset, agent_id=True, **FAST)
        o1, _ = plain.reset(seed=3)
        o2, _ = ided.reset(seed=3)
        d = plain.observation_space("uav_0").shape[0]
        assert d == N_LOCAL + N_WIND
        assert ided.observation_space("uav_0").shape[0] == d + n
        for i, a in enumerate(plain.possible_agents):
            np.testing.assert_array_equal(o2[a][:d], o1[a])
            np.testing.assert_array_equal(o2[a][d:], np.eye(n, dtype=np.float32)[i])
        assert ided.state_space.shape == plain.state_space.shape  # the state never carries ids


def test_discrete_action_mode():
    env = marl_vaa.parallel_env(action_mode="discrete", n_levels=5, max_cycles=5, **FAST)
    env.reset(seed=0)
    for a in env.possible_agents:
        assert env.action_space(a) == spaces.Discrete(5)
    levels = [0, 1, 2, 3, 4, 4, 2, 0]
    env.step({a: levels[i] for i, a in enumerate(env.agents)})
    np.testing.assert_allclose(env.core.weights[0].numpy(), np.array(levels) / 4.0, atol=1e-7)
    assert env.core.metrics.penalty[0] == 0
    with pytest.raises(ValueError, match=r"uav_3.*\[0, 4\]"):
        env.step({a: (7 if a == "uav_3" else 1) for a in env.agents})
    with pytest.raises(ValueError, match="uav_1.*integer"):
        env.step({a: (1.5 if a == "uav_1" else 1) for a in env.agents})
    g = gymnasium.make("marl_vaa/VAACentralised-v0", action_mode="discrete", n_levels=5, **FAST)
    assert g.action_space == spaces.MultiDiscrete([5] * 8)


# ============================================================================ determinism
def _episode(seed, steps, action_seed=0, **cfg):
    env = marl_vaa.parallel_env(**cfg)
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos, env.state())]
    for _ in range(steps):
        acts = {a: rng.uniform(-0.1, 1.1, size=(1,)).astype(np.float32) for a in env.agents}  # some out of range
        obs, rew, term, trunc, infos = env.step(acts)
        trace.append((obs, rew, term, trunc, infos, env.state()))
    return env, trace


def _assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_same(x, y)
    else:
        np.testing.assert_array_equal(a, b)


RICH = dict(wind="dryden", wind_speed=8.0, motion="hold", position_noise=0.01, wind_speed_noise=0.2,
            wind_direction_noise=0.05, **FAST)


def test_whole_episode_determinism_parallel():
    """Same seed + same actions -> identical obs/rewards/infos/states for all 200 steps (and beyond)."""
    e1, t1 = _episode(11, 200, **RICH)
    e2, t2 = _episode(11, 200, **RICH)
    assert len(t1) == 201 and t1[-1][3]["uav_0"] is True and not e1.agents  # ran to the time limit
    _assert_same(t1, t2)
    # a second, unseeded reset continues the generator identically in both
    o1, _ = e1.reset()
    o2, _ = e2.reset()
    _assert_same(o1, o2)
    # a different seed gives a different episode from the first observation on
    _, t3 = _episode(12, 3, **RICH)
    assert not np.array_equal(t1[0][2], t3[0][2])
    assert not np.array_equal(t1[3][5], t3[3][5])


def test_whole_episode_determinism_vector_cpu():
    def run(seed):
        v = SwarmVectorEnv(num_envs=3, seed=None, max_cycles=100, **RICH)
        g = torch.Generator().manual_seed(0)
        out = [v.reset(seed=seed)]
        for _ in range(210):  # two full episodes (auto-reset) and a bit
            out.append(v.step(torch.rand(3, 8, generator=g) * 1.2 - 0.1))
        return out

    a, b = run(5), run(5)
    assert bool(a[100][4].all()) and bool(a[200][4].all()) and not bool(a[150][4].any())
    _assert_same([_np(x) for x in a], [_np(x) for x in b])
    c = run(6)
    assert not torch.equal(a[0][1], c[0][1])
    assert not torch.equal(a[50][2], c[50][2])


def _np(x):
    if isinstance(x, torch.Tensor):
        return x.cpu().numpy()
    if isinstance(x, dict):
        return {k: _np(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_np(v) for v in x]
    return x


# ============================================================================ decentralisation
def _core(**cfg):
    c = load_env_config("paper-8", dtype="float64", **{**FAST, **cfg})
    core = SwarmCore(c, n_envs=1, seed=4)
    core.reset()
    for _ in range(3):  # move away from the start so every feature is non-trivial
        core.step(core.init_weights * 0.9)
    return core


def _reference_delta(core, est):
    """delta_i = phase_i + k (r_i - c) . u0 with c the centroid of the estimates (the shared phase centre)."""
    c = est.mean(0)
    u0 = torch.tensor(core.config.bs_position, dtype=est.dtype) - c
    u0 = u0 / u0.norm()
    return core.phases[0] + core.k * (est - c) @ u0


def test_weight_change_is_purely_own():
    core = _core()
    before = core.observe()[0].clone()
    core.weights[0, 5] = 0.123
    after = core.observe()[0]
    changed = (after != before)
    assert changed[5, COL["weight"]] and after[5, COL["weight"]] == 0.123
    changed[5, COL["weight"]] = False
    assert not changed.any()  # nothing else in any row moved


def test_position_change_with_fixed_phase_centre_changes_only_those_rows():
    """Moving UAV j by d and UAV m by -d keeps the centroid (phase centre) fixed: every other row is unchanged."""
    core = _core()
    before = core.observe()[0].clone()
    d = torch.tensor([0.03, -0.02, 0.05], dtype=torch.float64)
    core.estimates[0, 2] += d
    core.estimates[0, 6] -= d
    after = core.observe()[0]
    others = [i for i in range(8) if i not in (2, 6)]
    torch.testing.assert_close(after[others], before[others], rtol=0, atol=1e-9)
    torch.testing.assert_close(after[2, :3] - before[2, :3], d, rtol=0, atol=1e-12)
    torch.testing.assert_close(after[6, :3] - before[6, :3], -d, rtol=0, atol=1e-12)
    # 5 cm at lambda = 10 cm: the own phase feature changes a lot
    assert (after[2, COL["cos_delta"]:COL["sin_delta"] + 1] - before[2, COL["cos_delta"]:COL["sin_delta"] + 1]).abs().max() > 0.1


def test_single_position_change_own_columns_and_shared_phase_centre():
    """Moving only UAV j moves the swarm centroid by d/N, the phase centre shared by all rows.

    True decentralisation here: the own columns (dx, dy, dz, altitude, weight) of every other UAV
    and the shared wind columns are untouched; the other UAVs' cos/sin(delta) change only through
    the shared phase centre, exactly as delta_i = phase_i + k (r_i - c') . u0(c') predicts with the
    new centroid c'.
    """
    core = _core()
    before = core.observe()[0].clone()
    j = 4
    d = torch.tensor([0.04, 0.01, -0.03], dtype=torch.float64)
    core.estimates[0, j] += d
    after = core.observe()[0]
    own = [COL[k] for k in ("dx", "dy", "dz", "altitude", "weight")]
    wind = list(range(N_LOCAL, N_LOCAL + N_WIND))
    others = [i for i in range(8) if i != j]
    torch.testing.assert_close(after[others][:, own + wind], before[others][:, own + wind], rtol=0, atol=0)
    torch.testing.assert_close(after[j, :3] - before[j, :3], d, rtol=0, atol=1e-12)
    zhalf = 0.5 * (core.config.z_range[1] - core.config.z_range[0])
    torch.testing.assert_close(after[j, COL["altitude"]] - before[j, COL["altitude"]], d[2] / zhalf, rtol=0, atol=1e-12)
    delta = _reference_delta(core, core.estimates[0])
    torch.testing.assert_close(after[:, COL["cos_delta"]], torch.cos(delta), rtol=0, atol=1e-9)
    torch.testing.assert_close(after[:, COL["sin_delta"]], torch.sin(delta), rtol=0, atol=1e-9)
    # the shared phase centre really moved the other rows' phase features (k |d| / N ~ 0.4 rad)
    assert (after[others, COL["cos_delta"]] - before[others, COL["cos_delta"]]).abs().max() > 1e-3


def test_paper_observation_rows_are_purely_own():
    core = _core(observation="paper")
    before = core.observe()[0].clone()
    core.estimates[0, 1] += torch.tensor([0.1, 0.2, -0.3], dtype=torch.float64)
    after = core.observe()[0]
    others = [i for i in range(8) if i != 1]
    torch.testing.assert_close(after[others], before[others], rtol=0, atol=0)
    torch.testing.assert_close(after[1, :3], core.estimates[0, 1], rtol=0, atol=0)


def test_position_noise_is_per_uav_estimate():
    core = _core(position_noise=0.05)
    err = (core.estimates - core.positions)[0]
    assert 0.02 < float(err.std()) < 0.1
    obs = core.observe()[0]
    torch.testing.assert_close(obs[:, :3], (core.estimates - core.init_positions)[0], rtol=0, atol=1e-12)


# ============================================================================ reward and actions
@pytest.mark.parametrize("reward,w", [("ratio", 1.0), ("db", 1.0), ("ratio", 0.5), ("db", 0.0), ("db", 0.25)])
def test_reward_definition_from_step_info(reward, w):
    env = marl_vaa.parallel_env(preset="paper-8", reward=reward, max_cycles=12, wind="dryden", sidelobe_weight=w,
                                **FAST)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    while env.agents:
        acts = {a: rng.uniform(-0.3, 1.3, size=(1,)).astype(np.float32) for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        info = infos["uav_0"]
        raw = np.array([acts[a][0] for a in env.possible_agents], dtype=np.float64)
        p0 = np.abs(raw - raw.clip(0, 1)).mean()  # action_penalty = 1
        assert info["penalty"] == pytest.approx(p0, rel=1e-5, abs=1e-7)
        if reward == "ratio":
            expect = 10 ** (info["D_dB"] / 10) / 10 ** (w * info["M_dB"] / 10) - info["penalty"]
        else:
            expect = info["D_dB"] - w * info["M_dB"] - info["penalty"]
        assert len(set(rew.values())) == 1  # shared reward
        assert rew["uav_0"] == pytest.approx(expect, rel=1e-4, abs=1e-4)


@pytest.mark.parametrize("timing", ["decision", "interval", "end"])
@pytest.mark.parametrize("domain", ["sphere", "upper_hemisphere"])
def test_difference_reward_is_the_reward_minus_d_without_that_uav(timing, domain):
    cfg = load_env_config("realistic-8", reward="db", agent_reward="difference", beam_timing=timing,
                          directivity_domain=domain, dtype="float64", **FAST)
    core = SwarmCore(cfg, n_envs=3, seed=1)
    core.reset()
    shared = SwarmCore(cfg.replace(agent_reward="shared"), n_envs=3, seed=1)
    shared.reset()
    w = torch.rand(3, 8, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    w[0, 1:] = 0.0  # env 0: UAV 0 alone, so without it there is no beam (D floored)
    r, _ = core.step(w)
    r_shared, _ = shared.step(w)
    assert torch.equal(r, r_shared)  # the swarm's reward and the random draws are those of shared
    assert torch.equal(shared.agent_rewards, r_shared.unsqueeze(-1).expand(3, 8))
    for i in range(8):  # brute force: the same step flown with UAV i silent, scored on D alone
        alone = SwarmCore(cfg.replace(agent_reward="shared", sidelobe_weight=0.0), n_envs=3, seed=1)
        alone.reset()
        w_out = w.clone()
        w_out[:, i] = 0.0
        alone.step(w_out)
        torch.testing.assert_close(core.agent_rewards[:, i], r - alone.metrics.D_dB, rtol=0, atol=1e-9)
    assert core.agent_rewards[0, 0] == pytest.approx(float(r[0]) + 30.0)  # 10 log10 of the 1e-3 floor


def test_difference_reward_reaches_every_face():
    kw = dict(preset="realistic-8", reward="db", agent_reward="difference", max_cycles=4, **FAST)
    env = marl_vaa.parallel_env(**kw)
    env.reset(seed=3)
    _, rew, _, _, _ = env.step(const_actions(env, np.linspace(0.1, 1.0, 8)))
    assert len(set(rew.values())) == 8  # one reward per UAV
    assert list(rew.values()) == env.core.agent_rewards[0].tolist()
    vec = SwarmVectorEnv(num_envs=2, seed=3, **kw)
    _, _, info0 = vec.reset(seed=3)
    assert info0["agent_rewards"].shape == (2, 8) and not info0["agent_rewards"].any()
    _, _, reward, _, _, info = vec.step(torch.full((2, 8), 0.5))
    assert info["agent_rewards"].shape == (2, 8)
    assert not torch.equal(info["agent_rewards"], reward.unsqueeze(-1).expand(2, 8))
    with pytest.raises(ValueError, match="agent_reward: difference needs reward: db"):
        load_env_config("paper-8", reward="ratio", agent_reward="difference")
    with pytest.raises(ValueError, match="agent_reward"):
        load_env_config("paper-8", agent_reward="counterfactual")
    evaluation = load_env_config("realistic-8", reward="db", agent_reward="difference").for_evaluation()
    assert evaluation.agent_reward == "shared"  # every policy is scored on the swarm's reward


def test_core_penalty_exactly_outside_unit_interval():
    cfg = load_env_config("paper-8", action_penalty=2.0, **FAST)
    core = SwarmCore(cfg, n_envs=4, seed=0)
    core.reset()
    a = torch.full((4, 8), 0.5)
    a[1, 0], a[1, 3] = 1.5, -0.2  # outside
    a[2, 0], a[2, 1] = 0.0, 1.0  # on the bounds: no penalty
    a[3, :] = 1.0 + 1e-3
    reward, _ = core.step(a)
    m = core.metrics
    expect = torch.tensor([0.0, 2.0 * 0.7 / 8, 0.0, 2.0 * 1e-3])
    torch.testing.assert_close(m.penalty, expect, rtol=1e-4, atol=1e-7)
    assert (m.penalty[[0, 2]] == 0).all() and (m.penalty[[1, 3]] > 0).all()
    # the applied weights are the clipped actions
    assert core.weights[1, 0] == 1.0 and core.weights[1, 3] == 0.0 and core.weights[3].eq(1.0).all()
    torch.testing.assert_close(reward, m.D_lin / m.M_lin - m.penalty)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2.0, 3.0, allow_nan=False, width=32), min_size=8, max_size=8))
def test_core_penalty_property(actions):
    core = _penalty_core()
    core.step(torch.tensor([actions]))
    raw = np.asarray(actions, dtype=np.float64)
    outside = ((raw < 0) | (raw > 1)).any()
    p0 = float(core.metrics.penalty[0])
    assert (p0 > 0) == outside
    assert p0 == pytest.approx(np.abs(raw - raw.clip(0, 1)).mean(), rel=1e-5, abs=1e-7)


@functools.lru_cache(maxsize=None)
def _penalty_core_cached():
    core = SwarmCore(load_env_config("paper-8", **FAST), n_envs=1, seed=0)
    core.reset()
    return core


def _penalty_core():
    core = _penalty_core_cached()
    core.reset(seed=0)
    return core


def test_discrete_penalty_in_core():
    core = SwarmCore(load_env_config("paper-8", action_mode="discrete", n_levels=11, **FAST), n_envs=1, seed=0)
    core.reset()
    core.step(torch.tensor([[12, 10, 5, 0, -1, 3, 3, 3]]))
    torch.testing.assert_close(core.metrics.penalty, torch.tensor([(0.2 + 0.1) / 8]), rtol=1e-5, atol=1e-7)
    assert core.weights[0, 0] == 1.0 and core.weights[0, 4] == 0.0


def test_pettingzoo_face_does_not_clip_so_out_of_range_is_penalised():
    """The Box(0, 1) face passes raw values on: the core clips the weight and charges p0."""
    env = marl_vaa.parallel_env(**FAST)
    env.reset(seed=0)
    acts = {a: np.array([0.5], np.float32) for a in env.agents}
    acts["uav_2"] = np.array([1.5], np.float32)
    acts["uav_5"] = np.array([-0.2], np.float32)
    _, rew, _, _, infos = env.step(acts)
    assert infos["uav_0"]["penalty"] == pytest.approx(0.7 / 8, rel=1e-5)
    assert env.core.weights[0, 2] == 1.0 and env.core.weights[0, 5] == 0.0
    _, _, _, _, infos = env.step({a: np.array([0.5], np.float32) for a in env.agents})
    assert infos["uav_0"]["penalty"] == 0.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_agent(bad):
    env = marl_vaa.parallel_env(**FAST)
    env.reset(seed=0)
    acts = {a: np.array([0.5], np.float32) for a in env.agents}
    acts["uav_3"] = np.array([bad], np.float32)
    with pytest.raises(ValueError, match=r"uav_3.*not finite"):
        env.step(acts)


def test_wrong_shape_missing_and_unknown_agents():
    env = marl_vaa.parallel_env(**FAST)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    acts = {a: np.array([0.5], np.float32) for a in env.agents}
    with pytest.raises(ValueError, match=r"uav_6.*shape \(1,\)"):
        env.step({**acts, "uav_6": np.array([0.5, 0.5], np.float32)})
    with pytest.raises(ValueError, match=r"missing actions.*uav_7"):
        env.step({a: v for a, v in acts.items() if a != "uav_7"})
    with pytest.raises(ValueError, match=r"unknown agent.*uav_9"):
        env.step({**acts, "uav_9": np.array([0.5], np.float32)})
    # a rejected step changed nothing
    assert int(env.core.steps[0]) == 0
    env.step(acts)
    assert int(env.core.steps[0]) == 1


def test_core_rejects_bad_actions():
    core = _penalty_core()
    with pytest.raises(ValueError, match=r"shape \(1, 8\)"):
        core.step(torch.zeros(1, 7))
    a = torch.full((1, 8), 0.5)
    a[0, 6] = float("nan")
    with pytest.raises(ValueError, match="uav_6"):
        core.step(a)


def test_episode_over_requires_reset():
    env = marl_vaa.parallel_env(max_cycles=2, **FAST)
    env.reset(seed=0)
    for _ in range(2):
        _, _, term, trunc, _ = env.step({a: np.array([0.5], np.float32) for a in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    assert all(type(v) is bool for v in trunc.values())
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


# ============================================================================ physics seen through the env
def test_step_timing():
    """Current core.py timing: the weights are applied and the beam (and reward) measured at the decision
    instant t, then the wind moves the UAVs for dt and the next observation is taken at t + dt."""
    core = SwarmCore(load_env_config("paper-8", wind="constant", wind_speed=10.0, **FAST), n_envs=2, seed=0)
    core.reset()
    d_reset = core.metrics.D_dB.clone()
    x_t, w = core.positions.clone(), core.init_weights.clone()
    core.step(w)
    assert torch.allclose(core.t, torch.full((2,), 0.5)) and (core.steps == 1).all()
    assert (core.positions - x_t).norm(dim=-1).min() > 1.0  # drift carried every UAV ~5 m during the step
    at_t = core.measure(x_t, w, torch.zeros(2))
    torch.testing.assert_close(core.metrics.D_dB, at_t.D_dB)
    torch.testing.assert_close(core.metrics.D_dB, d_reset)  # same weights, same positions as at reset
    at_t_dt = core.measure(core.positions, w, torch.zeros(2))
    assert (at_t_dt.D_dB - core.metrics.D_dB).abs().min() > 0.1  # the beam after the move is another one
    # the observation is the one at t + dt
    torch.testing.assert_close(core.observe()[..., :3], core.positions - core.init_positions)


@pytest.mark.parametrize("preset, n", [("paper-8", 8), ("paper-16", 16)])
def test_start_is_at_the_optimum(preset, n):
    v = SwarmVectorEnv(preset=preset, num_envs=4, seed=0)
    _, state, info = v.reset()
    torch.testing.assert_close(info["D_dB"], info["oracle_D_dB"], rtol=0, atol=1e-3)
    torch.testing.assert_close(info["static_D_dB"], info["D_dB"], rtol=0, atol=1e-4)
    # spacings >> lambda: S ~ I and D -> N (9.03 / 12.04 dB)
    assert (info["D_dB"] - 10 * math.log10(n)).abs().max() < 0.15
    assert (info["M_dB"] <= 1e-4).all() and (info["penalty"] == 0).all()
    # with the oracle's optimum: unit max weight, all weights in [0, 1]
    w = v.core.weights
    assert ((w >= 0) & (w <= 1)).all() and torch.allclose(w.amax(-1), torch.ones(4))


def test_wind_decays_d_and_oracle_bounds_it():
    """Dryden turbulence + position hold: D decays on average; the oracle is an upper bound every step.

    Envs 0, 1 keep their initial weights (then static_D == D); envs 2, 3 play random weights.
    """
    v = SwarmVectorEnv(num_envs=4, seed=3, wind="dryden", wind_speed=8.0, motion="hold", max_cycles=60)
    _, _, info = v.reset()
    d0 = info["D_dB"].clone()
    g = torch.Generator().manual_seed(0)
    late = []
    for step in range(60):
        a = torch.rand(4, 8, generator=g)
        a[:2] = v.core.init_weights[:2]
        *_, trunc, info = v.step(a)
        assert (info["oracle_D_dB"] >= info["D_dB"] - 1e-3).all(), step
        torch.testing.assert_close(info["static_D_dB"][:2], info["D_dB"][:2], rtol=0, atol=1e-3)
        if step >= 40:
            late.append(info["D_dB"][:2])
    assert bool(trunc.all())
    assert float(torch.stack(late).mean()) < float(d0[:2].mean()) - 1.0  # decays by > 1 dB on average


WIND_NAMES = ["constant", "shear", "paper_turbulence", "dryden", "gust", "random"]


@pytest.mark.parametrize("wind", WIND_NAMES)
@pytest.mark.parametrize("motion", ["drift", "hold", "mixed"])
def test_extreme_wind_stays_finite(wind, motion):
    env = marl_vaa.parallel_env(wind=wind, wind_speed=50.0, motion=motion, max_cycles=8)
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    z_lo, z_hi = env.config.z_range
    steps = 0
    while env.agents:
        obs, rew, _, _, infos = env.step({a: rng.uniform(-0.5, 1.5, (1,)).astype(np.float32) for a in env.agents})
        steps += 1
        assert all(np.isfinite(o).all() for o in obs.values())
        assert all(np.isfinite(r) for r in rew.values())
        assert all(np.isfinite(v) for v in infos["uav_0"].values())
        assert np.isfinite(env.state()).all()
        z = env.core.positions[0, :, 2]
        assert bool(((z >= z_lo - 1e-4) & (z <= z_hi + 1e-4)).all())  # altitude bounds enforced
    assert steps == 8


# ============================================================================ Gymnasium face
def test_gymnasium_make_and_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("marl_vaa/VAACentralised-v0", preset="paper-8", max_cycles=20, **FAST)
    u = env.unwrapped
    assert env.action_space == spaces.Box(0.0, 1.0, (8,), np.float32)
    assert env.observation_space.shape == (u.core.state_dim,)
    check_env(u, skip_render_check=True)
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, u.core.state()[0].numpy())  # observation = global state
    assert "oracle_D_dB" not in info and {"D_dB", "M_dB", "penalty"} <= set(info)  # no NaN placeholder
    for t in range(20):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert term is False and trunc == (t == 19)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.full(8, np.nan))


def test_gymnasium_check_env_with_oracle_and_render():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("marl_vaa/VAACentralised-v0", preset="paper-16", max_cycles=5, render_mode="rgb_array")
    assert env.action_space.shape == (16,)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=1)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


# ============================================================================ vector env
def test_vector_shapes_and_auto_reset():
    v = SwarmVectorEnv(num_envs=3, seed=0, max_cycles=5, **FAST)
    obs, state, info = v.reset()
    assert obs.shape == (3, 8, v.obs_dim) and state.shape == (3, v.state_dim)
    assert v.obs_dim == N_LOCAL + N_WIND and v.state_dim == 8 * N_LOCAL + N_WIND + 3
    assert set(info) >= {"D_dB", "M_dB", "oracle_D_dB", "static_D_dB", "separation_violations", "penalty"}
    a = torch.full((3, 8), 0.7)
    for t in range(1, 5):
        obs, state, rew, term, trunc, info = v.step(a)
        assert rew.shape == (3,) and term.dtype == torch.bool and trunc.dtype == torch.bool
        assert not trunc.any() and not term.any() and torch.equal(info["final_obs"], obs)
        assert (v.core.steps == t).all()
    obs, state, rew, term, trunc, info = v.step(a)
    assert trunc.all() and not term.any()  # a time limit is a truncation, not a termination
    assert (v.core.steps == 0).all()  # auto-reset
    assert info["final_obs"].shape == obs.shape and info["final_state"].shape == state.shape
    assert torch.allclose(info["final_state"][:, -1], torch.ones(3))  # t/T = 1 at the end
    assert torch.allclose(state[:, -1], torch.zeros(3))  # t/T = 0 in the new episode
    torch.testing.assert_close(info["final_obs"][..., COL["weight"]], torch.full((3, 8), 0.7))
    assert torch.equal(obs[..., :3], torch.zeros(3, 8, 3))  # fresh start: no displacement yet
    # the metrics in info are those of the last step of the old episode, not of the new start
    torch.testing.assert_close(info["final_state"][:, -3] * 10, info["D_dB"])


def test_vector_reset_seed_reproducible():
    v = SwarmVectorEnv(num_envs=2, seed=None, **FAST)
    o1, s1, _ = v.reset(seed=9)
    v.step(torch.rand(2, 8))
    o2, s2, _ = v.reset(seed=9)
    assert torch.equal(o1, o2) and torch.equal(s1, s2)
    o3, s3, _ = v.reset(seed=10)
    assert not torch.equal(s1, s3)
    assert not torch.equal(s1[0], s1[1])  # the envs of one batch differ


def test_vector_partial_reset_only_touches_masked_envs():
    def make():
        v = SwarmVectorEnv(num_envs=4, seed=1, wind="shear", max_cycles=50, **FAST)
        v.reset()
        for _ in range(3):
            v.step(torch.full((4, 8), 0.8))
        return v

    v, ref = make(), make()
    mask = torch.tensor([True, False, True, False])
    before = {k: getattr(v.core, k).clone() for k in ("positions", "weights", "steps", "phases", "t")}
    d_before = v.core.metrics.D_dB.clone()
    v.core.reset(mask)
    for k, old in before.items():
        new = getattr(v.core, k)
        assert torch.equal(new[~mask], old[~mask]), k
    assert torch.equal(v.core.metrics.D_dB[~mask], d_before[~mask])
    assert (v.core.steps[mask] == 0).all() and (v.core.steps[~mask] == 3).all()
    assert not torch.equal(v.core.positions[mask], before["positions"][mask])
    assert (v.core.weights[mask] == v.core.init_weights[mask]).all()
    # deterministic wind: the untouched envs go on exactly as if nothing had happened
    for _ in range(3):
        _, s, r, *_ = v.step(torch.full((4, 8), 0.8))
        _, s_ref, r_ref, *_ = ref.step(torch.full((4, 8), 0.8))
        assert torch.equal(s[~mask], s_ref[~mask]) and torch.equal(r[~mask], r_ref[~mask])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_short_episode():
    v = SwarmVectorEnv(num_envs=4, seed=0, max_cycles=5, device="cuda", wind="dryden")
    obs, state, info = v.reset()
    assert obs.device.type == "cuda" and state.device.type == "cuda"
    for _ in range(6):
        obs, state, rew, term, trunc, info = v.step(torch.rand(4, 8, device="cuda"))
        assert torch.isfinite(obs).all() and torch.isfinite(state).all() and torch.isfinite(rew).all()
    assert (v.core.steps == 1).all()
    env = marl_vaa.parallel_env(device="cuda", max_cycles=5)
    env.reset(seed=0)
    while env.agents:
        _, rew, *_ = env.step({a: np.array([0.5], np.float32) for a in env.agents})
        assert np.isfinite(rew["uav_0"])
    # same seed on the same device: same episode start
    v2 = SwarmVectorEnv(num_envs=4, seed=0, max_cycles=5, device="cuda", wind="dryden")
    assert torch.equal(v2.reset()[1], SwarmVectorEnv(num_envs=4, seed=0, max_cycles=5, device="cuda",
                                                     wind="dryden").reset()[1])


def test_switching_every_uav_off_is_not_rewarded():
    """All-zero weights radiate nothing: D is floored and M counts as 0 dB, so the reward is the worst."""
    import torch as _t

    for reward in ("db", "ratio"):
        v = marl_vaa.SwarmVectorEnv(num_envs=2, seed=0, preset="paper-8", info_oracle=False, reward=reward)
        v.reset(seed=0)
        _, _, r_off, _, _, info = v.step(_t.zeros(2, 8))
        assert _t.all(info["M_dB"] == 0.0) and _t.all(info["D_dB"] <= -29.9)
        _, _, r_on, _, _, _ = v.step(v.core.init_weights.clone())
        assert _t.all(r_on > r_off)


def test_core_directivity_matches_physics_directivity():
    """The core's real-valued sphere directivity is the same number as marl_vaa.physics.directivity."""
    import torch as _t

    from marl_vaa.physics import directivity

    v = marl_vaa.SwarmVectorEnv(num_envs=3, seed=1, preset="paper-8", wind="dryden", motion="hold",
                                info_oracle=False, dtype="float64")
    v.reset(seed=1)
    for _ in range(5):
        v.step(_t.rand(3, 8, generator=_t.Generator().manual_seed(0), dtype=_t.float64))
    core = v.core
    w = _t.rand(3, 8, generator=_t.Generator().manual_seed(1), dtype=_t.float64)
    m = core.measure(core.positions, w, _t.zeros(3, dtype=_t.float64))
    c, u0 = core.bs_direction(core.positions)
    ref = directivity(core.positions - c.unsqueeze(1), _t.polar(w, core.phases), u0, core.config.wavelength)
    assert _t.allclose(m.D_lin, ref, rtol=1e-9)


def test_swarm_displacement_frame_removes_the_common_drift():
    """displacement_frame="swarm": dx, dy, dz and the velocity columns relative to the swarm means, so a
    rigid translation (drift in a constant wind) reads as zero; "start" reads the translation itself."""
    kw = dict(n_uavs=8, wind="constant", wind_speed=6.0, motion="drift", observe_velocity=True, info_oracle=False,
              sampler_params={"n_points": 256, "antipodal": True})
    rows = {}
    for frame in ("start", "swarm"):
        core = SwarmCore(load_env_config(**kw, displacement_frame=frame), 2, seed=0)
        core.reset()
        for _ in range(10):
            core.step(torch.ones(2, 8))
        rows[frame] = dict(zip(core.feature_names(), core.observe().unbind(-1)))
    start, swarm = rows["start"], rows["swarm"]
    assert torch.allclose(start["dx"], torch.full_like(start["dx"], 30.0), atol=1e-3)   # 6 m/s x 5 s along +x
    assert torch.allclose(start["vx"], torch.full_like(start["vx"], 6.0), atol=1e-4)
    for col in ("dx", "dy", "dz", "vx", "vy", "vz"):
        assert float(swarm[col].abs().max()) < 1e-3, col
    for col in ("altitude", "weight", "cos_delta", "sin_delta", "wind_speed"):
        assert torch.equal(swarm[col], start[col]), col
    with pytest.raises(ValueError, match="displacement_frame.*start.*swarm"):
        load_env_config(displacement_frame="centroid")


def test_mixed_motion_velocity_and_seeded_reset():
    """Under motion: mixed a drifting env's velocity columns read the wind from the first observation on (as
    under drift), and a seeded reset replays the same regimes whatever came before."""
    kw = dict(n_uavs=4, wind="constant", wind_speed=6.0, observe_velocity=True, info_oracle=False,
              sampler_params={"n_points": 256, "antipodal": True})
    cores = {m: SwarmCore(load_env_config(**kw, motion=m), 2, seed=0) for m in ("mixed", "drift", "hold")}
    for c in cores.values():
        c.reset(seed=0)
    mixed = cores["mixed"]
    assert mixed.motion.drifting.tolist() == [False, True]
    for _ in range(2):
        v = mixed.velocity_estimates()
        assert torch.allclose(v[1], cores["drift"].velocity_estimates()[1], atol=0.3)   # noise 0.05 m/s x a few
        assert torch.allclose(v[0], cores["hold"].velocity_estimates()[0], atol=0.3)
        assert float(v[1, :, 0].mean()) > 5.0 and float(v[0].abs().max()) < 1.0
        for c in cores.values():
            c.step(torch.ones(2, 4))
    mixed.reset()
    assert mixed.motion.drifting.tolist() == [True, False]
    mixed.reset(seed=0)
    assert mixed.motion.drifting.tolist() == [False, True]
    with pytest.raises(ValueError, match="displacement_frame: swarm .*observation: paper"):
        load_env_config(observation="paper", displacement_frame="swarm")


@pytest.mark.parametrize("seed", ["abc", -1, 1.5, 2**70, True])
def test_a_bad_seed_is_refused_in_one_line_everywhere(seed):
    """A seed that is not a non-negative integer is named, not cast (1.5 would silently be seed 1)."""
    msg = r"seed must be an integer in \[0, 2\*\*63 - 1\] or None"
    with pytest.raises(ValueError, match=msg):
        marl_vaa.parallel_env(seed=seed)
    env = marl_vaa.parallel_env()
    with pytest.raises(ValueError, match=msg):
        env.reset(seed=seed)
    env.reset(seed=np.int64(3))  # numpy integers are integers
    with pytest.raises(ValueError, match=msg):
        gymnasium.make("marl_vaa/VAACentralised-v0").reset(seed=seed)


def test_a_bad_device_is_named():
    with pytest.raises(ValueError, match=r"device 'tpu' is not a torch device; allowed: cpu, cuda, cuda:N"):
        marl_vaa.parallel_env(device="tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match=r"device 'cuda': this machine has no CUDA device"):
            marl_vaa.parallel_env(device="cuda")
