# ppo_la with the shared-parameter centralised actor on realistic-16 (interval-scored, noisy estimates).
# Train: marl-vaa train --config configs/ppo_la_shared-realistic-16.yaml
algo: ppo_la
seed: 0
run_dir: runs/ppo_la_shared-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: realistic-16       # interval-scored beam, RTK-like noisy estimates, velocity estimates, moderate Dryden, hold
  reward: db            # D_dB - M_dB - p0 (better conditioned than the ratio)
  info_oracle: false    # the trainer samples the oracle every train.oracle_every steps instead
train:
  actor: shared         # one per-UAV head over each UAV's state row + a mean-pooled swarm summary (docs/training.md)
  pool: mean
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10        # as for mappo-realistic (docs/training.md)
  total_env_steps: 2000000
  max_wall_time_s: 1800
  gamma: 0.0            # weights do not influence future states: a contextual bandit (docs/training.md)
  gae_lambda: 0.95
  lr: 0.003             # N samples per step through one head, as for mappo: mappo's step size and epochs
  lr_schedule: constant
  epochs: 3
  minibatches: 4
  clip_coef: 0.2
  value_clip: 0.2
  ent_coef: 0.001
  max_grad_norm: 0.5
  hidden: 32
checkpoint_every: 10
torch_threads: 1
