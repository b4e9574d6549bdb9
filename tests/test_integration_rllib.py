"""RLlib on the swarm: PPO with one shared policy and MAPPO with a centralised critic on the global
state, one or two training iterations each. Runs where the [rllib] extra is installed (.ci/run makes a
virtual environment for it)."""
import numpy as np
import pytest
import torch

pytest.importorskip("ray.rllib", reason="RLlib not installed: pip install 'marl-vaa[rllib]'")
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

import ray  # noqa: E402
from ray.rllib.core.columns import Columns  # noqa: E402

import marl_vaa  # noqa: E402
from marl_vaa.integrations.rllib import (POLICY, CentralCriticPPOModule, GlobalStateObservation,  # noqa: E402
                                         mappo_config, rllib_global_state_env, shared_ppo_config)

torch.set_num_threads(1)
ENV = {"preset": "paper-8", "max_cycles": 10, "info_oracle": False}
SMALL = dict(train_batch=160, minibatch=80, epochs=1)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    yield
    ray.shutdown()


def _weights(module):
    return [p.detach().clone() for p in module.parameters()]


def test_global_state_observation_wrapper():
    env = GlobalStateObservation(marl_vaa.parallel_env(preset="paper-8", max_cycles=3, info_oracle=False))
    obs, _ = env.reset(seed=0)
    assert env.observation_space("uav_3").contains(obs["uav_3"])
    for _ in range(3):
        obs, *_ = env.step({a: np.array([0.5], np.float32) for a in env.agents})
        np.testing.assert_array_equal(obs["uav_0"]["state"], env.unwrapped.state())
        assert env.observation_space("uav_5").contains(obs["uav_5"])
    assert not env.agents  # the time limit passes through
    r = rllib_global_state_env(ENV)
    assert set(r.get_agent_ids()) == {f"uav_{i}" for i in range(8)}


def test_shared_policy_ppo_trains(local_ray):
    algo = shared_ppo_config(ENV, **SMALL).build_algo()
    try:
        module = algo.get_module(POLICY)
        before = _weights(module)
        for _ in range(2):
            result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 2 * SMALL["train_batch"]
        assert np.isfinite(result["learners"][POLICY]["total_loss"])
        assert any(not torch.equal(b, p) for b, p in zip(before, algo.get_module(POLICY).parameters()))
    finally:
        algo.stop()


def test_mappo_central_critic_sees_the_state(local_ray):
    algo = mappo_config(ENV, hidden=32, **SMALL).build_algo()
    try:
        module = algo.get_module(POLICY)
        assert isinstance(module, CentralCriticPPOModule)
        state_dim = marl_vaa.parallel_env(**ENV).state_space.shape[0]
        assert module.critic[0].in_features == state_dim and module.actor[0].in_features == 10
        before = _weights(module)
        result = algo.train()
        assert np.isfinite(result["learners"][POLICY]["vf_loss"])
        module = algo.get_module(POLICY)
        assert any(not torch.equal(b, p) for b, p in zip(before, module.parameters()))
        # the value depends on the global state only, the action distribution on the local observation only
        obs, state = torch.zeros(2, 10), torch.stack([torch.zeros(state_dim), torch.ones(state_dim)])
        batch = {Columns.OBS: {"obs": obs, "state": state}}
        with torch.no_grad():
            v = module.compute_values(batch)
            dist = module.forward_inference(batch)[Columns.ACTION_DIST_INPUTS]
        assert v.shape == (2,) and v[0] != v[1]
        torch.testing.assert_close(dist[0], dist[1])
    finally:
        algo.stop()
