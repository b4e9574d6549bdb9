"""Every face reports the same info keys with the same types at reset and on every step, over whole
episodes and several resets (ecosystem wrappers build their info specs from the reset info)."""
import gymnasium
import numpy as np
import pytest
import torch

import marl_vaa
from marl_vaa.envs.info import INFO_KEYS, TRUNCATION_KEY, info_keys

torch.set_num_threads(1)

T = 4  # short episodes: three resets cover several time-limit boundaries
TYPES = {k: float for k in INFO_KEYS} | {"separation_violations": int, TRUNCATION_KEY: bool}


def _check(info: dict, truncated: bool, oracle: bool):
    assert tuple(info) == INFO_KEYS if oracle else tuple(k for k in INFO_KEYS if k != "oracle_D_dB")
    for k, v in info.items():
        assert type(v) is TYPES[k], (k, type(v))
        assert k == TRUNCATION_KEY or np.isfinite(v), k
    assert info[TRUNCATION_KEY] is truncated


def test_info_keys_of_a_config():
    assert info_keys(marl_vaa.load_env_config("paper-8")) == INFO_KEYS
    assert "oracle_D_dB" not in info_keys(marl_vaa.load_env_config("paper-8", info_oracle=False))


@pytest.mark.parametrize("oracle", [False, True])
def test_parallel_env_info_keys_stable(oracle):
    env = marl_vaa.parallel_env(preset="paper-8", max_cycles=T, info_oracle=oracle)
    for episode in range(3):
        obs, infos = env.reset(seed=episode if episode < 2 else None)
        assert set(infos) == set(env.possible_agents)
        for info in infos.values():  # at reset: the flag of the previous episode's end (SuperSuit merges it)
            _check(info, episode > 0, oracle)
        t = 0
        while env.agents:
            obs, rew, term, trunc, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
            t += 1
            assert set(infos) == set(env.possible_agents)
            for a, info in infos.items():
                _check(info, t == T, oracle)
                assert trunc[a] is (t == T)
        assert t == T


def test_aec_env_info_keys_stable():
    env = marl_vaa.env(preset="paper-8", max_cycles=T, info_oracle=False)
    for episode in range(3):
        env.reset(seed=episode)
        for agent in env.agents:
            _check(env.infos[agent], episode > 0, False)
        cycles = 0
        for agent in env.agent_iter():
            obs, rew, term, trunc, info = env.last()
            if agent == env.possible_agents[0]:
                cycles += 1
            _check(info, trunc or (cycles == 1 and episode > 0), False)  # first cycle: the reset info
            env.step(None if term or trunc else env.action_space(agent).sample())
        assert cycles == T + 1  # T live cycles, then one to hand each agent its truncation


def test_gymnasium_env_info_keys_stable():
    env = gymnasium.make("marl_vaa/VAACentralised-v0", preset="paper-8", max_cycles=T, info_oracle=False)
    for episode in range(3):
        _, info = env.reset(seed=episode)
        _check(info, False, False)
        for t in range(1, T + 1):
            _, _, term, trunc, info = env.step(env.action_space.sample())
            _check(info, t == T, False)
            assert trunc is (t == T) and term is False


def test_vector_env_info_keys_stable():
    v = marl_vaa.SwarmVectorEnv(num_envs=3, seed=0, max_cycles=T, info_oracle=False)
    obs, state, info = v.reset(seed=1)
    keys = set(info)
    assert keys == set(INFO_KEYS) | {"final_obs", "final_state", "agent_rewards"}
    a = torch.full((3, 8), 0.5)
    for t in range(1, 3 * T + 1):
        obs, state, rew, term, trunc, info = v.step(a)
        assert set(info) == keys
        assert info[TRUNCATION_KEY].dtype == torch.bool and info[TRUNCATION_KEY].shape == (3,)
        assert torch.equal(info[TRUNCATION_KEY], trunc & ~term)
        assert bool(trunc.all()) is (t % T == 0)
        assert info["final_obs"].shape == obs.shape and info["final_state"].shape == state.shape
        assert torch.equal(info["agent_rewards"], rew.unsqueeze(-1).expand(3, 8))  # agent_reward: shared
        if not trunc.any():  # no reset: the final observation is the returned one
            assert torch.equal(info["final_obs"], obs) and torch.equal(info["final_state"], state)
        assert torch.isnan(info["oracle_D_dB"]).all()  # tensors keep the column, NaN without the oracle


def test_parallel_env_reset_mid_episode_is_not_marked_truncated():
    env = marl_vaa.parallel_env(preset="paper-8", max_cycles=T, info_oracle=False)
    env.reset(seed=0)
    for _ in range(T):
        env.step({a: np.array([0.5], np.float32) for a in env.agents})
    env.reset(seed=1)
    env.step({a: np.array([0.5], np.float32) for a in env.agents})
    _, infos = env.reset(seed=2)  # the episode before was cut by the user, not by the time limit
    assert all(info[TRUNCATION_KEY] is False for info in infos.values())
