"""Training entry scripts and report scripts over the marl_vaa library (run from the repository root).

Training:
    python -m train.recurrent_ppo --algo mappo --preset paper-8      # MAPPO / PPO-LA (recurrent PPO)
    python -m train.sb3_baselines --algo sac --preset paper-8        # PPO / DDPG / SAC / DQN (Stable-Baselines3)
    python -m train.experiment_runs --config configs/experiments/quick.yaml   # every run of an experiment

Reports:
    python -m train.training_report --out out/training   # docs/training.md (the training study)
    python train/ablation_summary.py      # what each part of the learner is worth (docs/ablation results)
    python -m train.publish_report out/comparison docs/results.md   # a comparison into docs/results.md

Each script is a thin layer over public names of marl_vaa; ``python -m train.X --help`` lists its options.
"""
