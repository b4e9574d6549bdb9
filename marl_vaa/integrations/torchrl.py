"""TorchRL: the PettingZoo face through ``torchrl.envs.PettingZooWrapper``, and MAPPO modules for it.

All UAVs form one group ``"agents"`` (shared reward, one shared actor); ``return_state=True`` puts the
global state under ``"state"`` for a centralised critic. Needs ``pip install marl-vaa[torchrl]``.
"""

from __future__ import annotations

from typing import Optional

from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import MarlGroupMapType
from torchrl.modules import MLP, MultiAgentMLP, ProbabilisticActor, TanhNormal

from ..envs.pettingzoo_env import parallel_env

GROUP = "agents"  #: the TensorDict group holding every UAV


def torchrl_env(preset: Optional[str] = "paper-8", *, seed: Optional[int] = None, device="cpu",
                **overrides) -> PettingZooWrapper:
    """The swarm as a TorchRL env: ``(GROUP, "observation")`` [N, obs_dim], ``(GROUP, "action")`` [N, 1]
    weights in [0, 1], ``(GROUP, "reward")`` [N, 1], ``(GROUP, "info", key)`` for every info key and the
    global ``"state"`` [state_dim]. ``overrides`` are env config keys (``max_cycles=20, wind="dryden"``)."""
    env = parallel_env(preset=preset, **overrides)
    return PettingZooWrapper(env, return_state=True, group_map=MarlGroupMapType.ALL_IN_ONE_GROUP, use_mask=False,
                             seed=seed, device=device)


def mappo_modules(env: PettingZooWrapper, hidden: int = 64) -> tuple[ProbabilisticActor, TensorDictSequential]:
    """A decentralised actor shared by all UAVs (TanhNormal weights in [0, 1] from the local observation)
    and a centralised critic on the global ``"state"`` whose value is given to every agent
    (``(GROUP, "state_value")`` [N, 1]): the design's MAPPO, as TorchRL modules for ``ClipPPOLoss``."""
    n = len(env.group_map[GROUP])
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    state_dim = env.observation_spec["state"].shape[-1]
    spec = env.full_action_spec[GROUP, "action"]
    net = nn.Sequential(MultiAgentMLP(obs_dim, 2 * spec.shape[-1], n_agents=n, centralised=False, share_params=True,
                                      device=env.device, depth=2, num_cells=hidden, activation_class=nn.Tanh),
                        NormalParamExtractor())
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        spec=spec, in_keys=[(GROUP, "loc"), (GROUP, "scale")], out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal, distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
        return_log_prob=True)
    value = TensorDictModule(MLP(in_features=state_dim, out_features=1, depth=2, num_cells=hidden,
                                 activation_class=nn.Tanh, device=env.device),
                             in_keys=["state"], out_keys=["state_value"])
    spread = TensorDictModule(lambda v: v.unsqueeze(-2).expand(*v.shape[:-1], n, 1),
                              in_keys=["state_value"], out_keys=[(GROUP, "state_value")])
    return actor, TensorDictSequential(value, spread)
