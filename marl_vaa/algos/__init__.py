"""Learning algorithms and evaluation policies.

- :mod:`.ppo`: recurrent PPO (MAPPO and PPO-LA wirings) and its evaluation ``RecurrentPolicy``.
- :mod:`.networks`: its actor and critic networks (flat or shared-parameter centralised actor, LSTM or
  MLP, centralised or local critic).
- :mod:`.policies`: the evaluation-policy interface, the reference policies (static, phase_rule,
  oracle, gradient_oracle) and the policy file format (``save_policy`` / ``load_policy``).
- :mod:`.rules`: the hand-made decentralised rules (consensus_rule, velocity_rule, kalman_rule,
  kalman_consensus_rule); :mod:`.references`: the clairvoyant ceilings (clairvoyant_local,
  clairvoyant_consensus, clairvoyant). Both are registered in ``POLICY_NAMES`` here.
- :mod:`.sb3_baselines`: Stable-Baselines3 baselines (ppo, ddpg, sac, dqn); imported lazily, so
  ``import marl_vaa.algos`` does not import Stable-Baselines3.
- :mod:`.registry`: every algorithm name (``ALGOS``), readable without Stable-Baselines3.
"""

from .policies import (
    POLICY_NAMES,
    GradientOraclePolicy,
    OraclePolicy,
    PhaseRulePolicy,
    Policy,
    StaticPolicy,
    load_policy,
    make_policy,
    retarget,
    save_policy,
)
from .ppo import WIRINGS, ActorCritic, PPOConfig, RecurrentPolicy, RecurrentPPO, compute_gae
from .references import REFERENCE_POLICIES
from .rules import RULE_POLICIES
from .registry import ALGOS, RECURRENT_ALGOS, SB3_ALGOS

POLICY_NAMES.update(RULE_POLICIES)  # the one registry of non-learning policy names (algos.policies)
POLICY_NAMES.update(REFERENCE_POLICIES)

_SB3_NAMES = ("CentralisedVecEnv", "SB3Policy", "train_sb3")


def __getattr__(name):
    if name in _SB3_NAMES:
        from . import sb3_baselines

        return getattr(sb3_baselines, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["PPOConfig", "RecurrentPPO", "RecurrentPolicy", "ActorCritic", "compute_gae", "WIRINGS", "Policy",
           "StaticPolicy", "PhaseRulePolicy", "OraclePolicy", "GradientOraclePolicy", "POLICY_NAMES", "make_policy",
           "save_policy", "load_policy", "retarget", "ALGOS", "RECURRENT_ALGOS", "SB3_ALGOS", *_SB3_NAMES]
