"""Train MAPPO or PPO-LA (recurrent PPO on the batched core) on one preset.

    python -m train.recurrent_ppo --algo mappo --preset paper-8 [--seed 0] [--set train.total_env_steps=200000]

MAPPO: decentralised, a shared LSTM actor on each UAV's local observation with a centralised critic;
PPO-LA: one centralised LSTM actor on the global state (the paper's learner). The config is
configs/<algo>-<preset>.yaml; the run directory holds config.yaml, progress.csv, TensorBoard logs,
checkpoints and policy.pt (see marl-vaa train --help, which resumes a run with --resume RUN_DIR).
"""

from __future__ import annotations

from marl_vaa.train import RECURRENT_ALGOS

from .common import build_parser, run

PROG = "python -m train.recurrent_ppo"


def main(argv=None):
    """Parse the options and train one recurrent-PPO run; returns the policy file."""
    return run(build_parser(PROG, __doc__, RECURRENT_ALGOS).parse_args(argv), PROG)


if __name__ == "__main__":
    main()
