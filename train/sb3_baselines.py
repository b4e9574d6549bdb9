"""Train a Stable-Baselines3 baseline (PPO, DDPG, SAC or DQN) on the centralised Gymnasium face.

    python -m train.sb3_baselines --algo sac --preset paper-8 [--seed 0] [--set train.total_env_steps=50000]

One policy for the whole swarm on the global state (DQN on discrete weight levels). The config is
configs/<algo>-<preset>.yaml; needs the optional extra: pip install -e ".[baselines]".
"""

from __future__ import annotations

from marl_vaa.train import SB3_ALGOS

from .common import build_parser, run

PROG = "python -m train.sb3_baselines"


def main(argv=None):
    """Parse the options and train one SB3 run; returns the policy file."""
    return run(build_parser(PROG, __doc__, SB3_ALGOS).parse_args(argv), PROG)


if __name__ == "__main__":
    main()
