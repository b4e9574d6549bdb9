"""RLlib (new API stack): the swarm as a multi-agent env, PPO with one shared policy, and MAPPO with a
centralised critic on the global state.

- :func:`rllib_env` wraps ``marl_vaa.parallel_env`` in RLlib's ``ParallelPettingZooEnv``.
- :class:`GlobalStateObservation` gives every agent ``{"obs": local observation, "state": env.state()}``
  (RLlib's PettingZoo wrapper passes only per-agent observations, so the state rides along under its
  own key); :class:`CentralCriticPPOModule` acts on ``"obs"`` and values ``"state"``.
- :func:`shared_ppo_config` / :func:`mappo_config`: ``PPOConfig`` with one policy ``"shared"`` for every
  UAV (parameter sharing, the design's decentralised actor).

Needs ``pip install marl-vaa[rllib]``. Environment config keys are those of ``marl_vaa.parallel_env``
(``{"preset": "paper-8", "max_cycles": 20, ...}``).
"""

from __future__ import annotations

from typing import Optional

from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis.value_function_api import ValueFunctionAPI
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.core.rl_module.torch import TorchRLModule
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env
from torch import nn

from ..envs.pettingzoo_env import parallel_env

POLICY = "shared"  #: the one policy every UAV maps to
ENV_NAME = "marl_vaa"  #: RLlib env name of :func:`rllib_env`
MAPPO_ENV_NAME = "marl_vaa_global_state"  #: RLlib env name of the env with the global state per agent


class GlobalStateObservation(BaseParallelWrapper):
    """Each agent observes ``{"obs": its local observation, "state": the global state}`` (float32)."""

    def __init__(self, env):
        super().__init__(env)
        self._space = spaces.Dict({"obs": env.observation_space(env.possible_agents[0]), "state": env.state_space})

    def observation_space(self, agent: str) -> spaces.Space:
        """Dict of the local observation Box and the global state Box."""
        return self._space

    def _with_state(self, obs: dict) -> dict:
        state = self.env.state()
        return {a: {"obs": o, "state": state} for a, o in obs.items()}

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        """As the wrapped env's reset, with the state in every observation."""
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._with_state(obs), infos

    def step(self, actions: dict):
        """As the wrapped env's step, with the state in every observation."""
        obs, rew, term, trunc, infos = self.env.step(actions)
        return self._with_state(obs), rew, term, trunc, infos


def rllib_env(env_config: Optional[dict] = None) -> ParallelPettingZooEnv:
    """RLlib multi-agent env over ``marl_vaa.parallel_env(**env_config)``."""
    return ParallelPettingZooEnv(parallel_env(**dict(env_config or {})))


def rllib_global_state_env(env_config: Optional[dict] = None) -> ParallelPettingZooEnv:
    """As :func:`rllib_env`, every agent also observing the global state (:class:`GlobalStateObservation`)."""
    return ParallelPettingZooEnv(GlobalStateObservation(parallel_env(**dict(env_config or {}))))


def _mlp(i: int, o: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, o))


class CentralCriticPPOModule(TorchRLModule, ValueFunctionAPI):
    """MAPPO's actor and critic for RLlib's PPO: a diagonal Gaussian over the weight from ``obs["obs"]``
    (RLlib clips it to [0, 1]), a value from ``obs["state"]``. ``model_config``: ``{"hidden": 64}``."""

    def setup(self):
        hidden = int((self.model_config or {}).get("hidden", 64))
        obs_dim = self.observation_space["obs"].shape[0]
        state_dim = self.observation_space["state"].shape[0]
        act_dim = self.action_space.shape[0]
        self.actor = _mlp(obs_dim, 2 * act_dim, hidden)
        self.critic = _mlp(state_dim, 1, hidden)

    def _forward(self, batch, **kwargs):
        return {Columns.ACTION_DIST_INPUTS: self.actor(batch[Columns.OBS]["obs"])}

    def compute_values(self, batch, embeddings=None):
        """Value of the global state, shape [batch]."""
        return self.critic(batch[Columns.OBS]["state"]).squeeze(-1)


def _base(env: str, env_config: dict, module: RLModuleSpec, train_batch: int, minibatch: int, epochs: int) -> PPOConfig:
    return (PPOConfig()
            .environment(env, env_config=dict(env_config), clip_actions=True)
            .env_runners(num_env_runners=0, rollout_fragment_length="auto")
            .multi_agent(policies={POLICY}, policy_mapping_fn=lambda agent_id, *args, **kwargs: POLICY)
            .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY: module}))
            .training(train_batch_size_per_learner=train_batch, minibatch_size=minibatch, num_epochs=epochs))


def register_envs() -> None:
    """Register :data:`ENV_NAME` and :data:`MAPPO_ENV_NAME` with Ray Tune (done by the config builders)."""
    register_env(ENV_NAME, rllib_env)
    register_env(MAPPO_ENV_NAME, rllib_global_state_env)


def shared_ppo_config(env_config: Optional[dict] = None, *, train_batch: int = 4000, minibatch: int = 128,
                      epochs: int = 10) -> PPOConfig:
    """PPO with one shared policy (RLlib's default MLP, its own value head on the local observation)."""
    register_envs()
    return _base(ENV_NAME, env_config or {}, RLModuleSpec(), train_batch, minibatch, epochs)


def mappo_config(env_config: Optional[dict] = None, *, hidden: int = 64, train_batch: int = 4000,
                 minibatch: int = 128, epochs: int = 10) -> PPOConfig:
    """MAPPO: one shared decentralised actor, a centralised critic on the global state."""
    register_envs()
    module = RLModuleSpec(module_class=CentralCriticPPOModule, model_config={"hidden": hidden})
    return _base(MAPPO_ENV_NAME, env_config or {}, module, train_batch, minibatch, epochs)


__all__ = ["CentralCriticPPOModule", "GlobalStateObservation", "POLICY", "mappo_config", "register_envs",
           "rllib_env", "rllib_global_state_env", "shared_ppo_config"]
