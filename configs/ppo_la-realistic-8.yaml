# ppo_la (the paper's flat PPO-LA) on realistic-8: interval-scored beam, noisy estimates.
# Train: marl-vaa train --config configs/ppo_la-realistic-8.yaml
algo: ppo_la
seed: 0
run_dir: runs/ppo_la-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: realistic-8       # interval-scored beam, RTK-like noisy estimates, velocity estimates, moderate Dryden, hold
  reward: db            # D_dB - M_dB - p0 (better conditioned than the ratio)
  info_oracle: false    # the trainer samples the oracle every train.oracle_every steps instead
train:
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10        # as for mappo-realistic (docs/training.md)
  total_env_steps: 2000000
  max_wall_time_s: 1800
  gamma: 0.0            # still a contextual bandit: the held weights' interval score is this step's reward
  gae_lambda: 0.95
  lr: 0.001
  lr_schedule: kl_adaptive   # the joint N-dim Beta moves fast: keep KL near target_kl
  target_kl: 0.02
  epochs: 10
  minibatches: 1
  clip_coef: 0.2
  value_clip: 0.2
  ent_coef: 0.001
  max_grad_norm: 0.5
  hidden: 64
checkpoint_every: 10
torch_threads: 1
