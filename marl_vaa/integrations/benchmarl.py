"""BenchMARL: the swarm as a BenchMARL task, so its algorithms (MAPPO, IPPO, MASAC, ...) and models
run on any preset.

``swarm_task("paper-8", max_cycles=50)`` (any name of ``marl_vaa.preset_names()``) or
``SwarmTask.PAPER_8.get_task({"max_cycles": 50})`` gives a ``TaskClass`` for
``benchmarl.experiment.Experiment``. The env is ``marl_vaa.parallel_env`` through TorchRL's
``PettingZooWrapper``: one group ``"agents"``, continuous weights in [0, 1] (or Discrete levels with
``action_mode="discrete"``), the global state for centralised critics. Needs
``pip install marl-vaa[benchmarl]`` (BenchMARL pins its own torchrl: use a separate environment from
the ``[torchrl]`` extra).
"""

from __future__ import annotations

import copy
from typing import Callable, Dict, List, Optional

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper
from torchrl.envs.utils import MarlGroupMapType

from ..config import load_env_config, preset_names
from ..envs.pettingzoo_env import parallel_env

GROUP = "agents"


def _group_keys(spec: Composite, groups, keep: str) -> Composite:
    spec = spec.clone()
    for group in groups:
        for key in list(spec[group].keys()):
            if key != keep:
                del spec[group][key]
    if "state" in spec.keys():
        del spec["state"]
    return spec


class SwarmTaskClass(TaskClass):
    """A BenchMARL task over one preset; ``config`` = ``{"preset": name, **env config overrides}``."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: Optional[int], device) -> Callable[[], EnvBase]:
        config = copy.deepcopy(self.config)
        preset = config.pop("preset")
        if not continuous_actions and config.get("action_mode", "continuous") != "discrete":
            config["action_mode"] = "discrete"

        def make() -> EnvBase:
            return PettingZooWrapper(parallel_env(preset=preset, **config), return_state=True, use_mask=False,
                                     group_map=MarlGroupMapType.ALL_IN_ONE_GROUP, categorical_actions=True,
                                     seed=seed, device=device)

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(env.max_cycles)  # the PettingZoo env's, forwarded by the wrapper

    def group_map(self, env: EnvBase) -> Dict[str, List[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return _group_keys(env.observation_spec, self.group_map(env), "observation")

    def info_spec(self, env: EnvBase) -> Optional[Composite]:
        return _group_keys(env.observation_spec, self.group_map(env), "info")

    def state_spec(self, env: EnvBase) -> Optional[Composite]:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    def action_mask_spec(self, env: EnvBase) -> Optional[Composite]:
        return None

    @staticmethod
    def env_name() -> str:
        return "marl_vaa"


class SwarmTask(Task):
    """The bundled presets as BenchMARL task names (``swarm_task`` takes any preset name)."""

    PAPER_8 = None
    PAPER_16 = None

    @staticmethod
    def associated_class():
        return SwarmTaskClass

    def get_task(self, config: Optional[dict] = None) -> TaskClass:
        """The task of this preset with env config overrides ``config`` (no YAML lookup)."""
        return swarm_task(self.name.lower().replace("_", "-"), **(config or {}))

    def get_from_yaml(self, path: Optional[str] = None) -> TaskClass:
        """The preset itself (the swarm's configs are the package's presets, not BenchMARL YAML)."""
        return self.get_task()


def swarm_task(preset: str = "paper-8", **overrides) -> SwarmTaskClass:
    """BenchMARL task of a preset (``marl_vaa.preset_names()``) with env config overrides; checked now."""
    if preset not in preset_names():
        raise ValueError(f"unknown preset {preset!r}; presets are {', '.join(preset_names())}")
    load_env_config(preset, **overrides)  # one clear error for a bad key or value, before BenchMARL starts
    return SwarmTaskClass(name=preset.upper().replace("-", "_"), config={"preset": preset, **overrides})
