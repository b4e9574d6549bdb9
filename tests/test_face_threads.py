"""The B = 1 faces step with their own intra-op thread count and give the caller's back."""
import gymnasium
import numpy as np
import pytest
import torch

import marl_vaa


def _record_threads(env):
    seen = []
    step = env.core.step

    def spy(actions):
        seen.append(torch.get_num_threads())
        return step(actions)

    env.core.step = spy
    return seen


@pytest.mark.parametrize("num_threads, inside", [(1, 1), (None, 2)])
def test_parallel_env_scopes_threads(num_threads, inside):
    prev = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        env = marl_vaa.parallel_env(preset="paper-8", max_cycles=3, info_oracle=False, num_threads=num_threads)
        seen = _record_threads(env)
        env.reset(seed=0)
        while env.agents:
            env.step({a: np.array([0.5], np.float32) for a in env.agents})
            assert torch.get_num_threads() == 2  # the caller's setting is back after every step
        assert seen == [inside] * 3
    finally:
        torch.set_num_threads(prev)


def test_gymnasium_env_scopes_threads():
    prev = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        env = gymnasium.make("marl_vaa/VAACentralised-v0", max_cycles=3, info_oracle=False)
        seen = _record_threads(env.unwrapped)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        assert seen == [1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(prev)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True])
def test_bad_num_threads_is_one_clear_error(bad):
    with pytest.raises(ValueError, match="num_threads must be a positive integer or None"):
        marl_vaa.parallel_env(preset="paper-8", num_threads=bad)
