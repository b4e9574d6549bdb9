"""The learning algorithms by name: what ``marl-vaa train``, the training configs and the experiment
files accept. Importable without Stable-Baselines3 (an optional extra), so validation and help text
never need it.

- recurrent PPO wirings (:mod:`.ppo`, ``ppo.WIRINGS``): ``mappo``, ``ppo_la``;
- model-based (:mod:`.beam_gradient`): ``beamgrad``, MAPPO's decentralised actor trained by the gradient
  of the beam model (told the beam model and, in training, the true positions);
- Stable-Baselines3 baselines (:mod:`.sb3_baselines`): ``ppo``, ``ddpg``, ``sac`` (one centralised
  agent) and ``dqn`` (parameter sharing over the UAVs on discrete weight levels).

A new algorithm is added here (its name and family) and in the module that trains it.
"""

from __future__ import annotations

from .ppo import WIRINGS

__all__ = ["MODEL_BASED_ALGOS", "RECURRENT_ALGOS", "SB3_ALGOS", "SB3_CENTRALISED_ALGOS", "SB3_ACTION_MODES", "ALGOS", "algo_family"]

MODEL_BASED_ALGOS: tuple[str, ...] = ("beamgrad",)
#: the algorithms of this project's own trainer loop (recurrent actors, checkpointed, resumable exactly)
RECURRENT_ALGOS: tuple[str, ...] = WIRINGS + MODEL_BASED_ALGOS
SB3_CENTRALISED_ALGOS: tuple[str, ...] = ("ppo", "ddpg", "sac")
SB3_ALGOS: tuple[str, ...] = SB3_CENTRALISED_ALGOS + ("dqn",)
#: the action mode each SB3 baseline trains in (None: the config's own, continuous or discrete)
SB3_ACTION_MODES: dict[str, str | None] = {"ppo": None, "sac": "continuous", "ddpg": "continuous", "dqn": "discrete"}
ALGOS: tuple[str, ...] = RECURRENT_ALGOS + SB3_ALGOS


def algo_family(algo: str) -> str:
    """``"recurrent"`` or ``"sb3"`` for an algorithm name; ValueError naming the allowed ones."""
    if algo in RECURRENT_ALGOS:
        return "recurrent"
    if algo in SB3_ALGOS:
        return "sb3"
    raise ValueError(f"unknown algorithm {algo!r}; allowed: {', '.join(ALGOS)}")
