# mappo on realistic-16: interval-scored beam, noisy estimates, shared centroid + wind estimate (--set env.shared=phasor for the phasor).
# Train: marl-vaa train --config configs/mappo-realistic-16.yaml
algo: mappo
seed: 0
run_dir: runs/mappo-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: realistic-16       # interval-scored beam, RTK-like noisy estimates, velocity estimates, moderate Dryden, hold
  reward: db            # D_dB - M_dB - p0 (better conditioned than the ratio)
  info_oracle: false    # the trainer samples the oracle every train.oracle_every steps instead
train:
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10        # 25 (12.5 s) learnt slower at 48k env steps (docs/training.md): the paper-preset value
  total_env_steps: 2000000
  max_wall_time_s: 1800
  gamma: 0.0            # still a contextual bandit: the held weights' interval score is this step's reward
  gae_lambda: 0.95
  lr: 0.003
  lr_schedule: constant
  epochs: 3             # 6 learnt slower on one seed at 400k env steps (docs/training.md), unlike at 8 UAVs
  minibatches: 4
  clip_coef: 0.2
  value_clip: 0.2
  ent_coef: 0.001
  max_grad_norm: 0.5
  hidden: 32            # 64 learnt slower at 48k env steps (docs/training.md): the paper-preset width
checkpoint_every: 10
torch_threads: 1
