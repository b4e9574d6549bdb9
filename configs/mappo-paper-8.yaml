# mappo on paper-8: moderate Dryden turbulence, position hold (the headline training scenario).
# Train: marl-vaa train --config configs/mappo-paper-8.yaml
algo: mappo
seed: 0
run_dir: runs/mappo-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: paper-8
  wind: dryden
  wind_speed: 5.0
  wind_params: {intensity: moderate}
  motion: hold
  reward: db            # D_dB - M_dB - p0: the paper's D/M read in decibels (better conditioned)
  info_oracle: false    # the trainer samples the oracle every train.oracle_every steps instead
train:
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10
  total_env_steps: 2000000
  max_wall_time_s: 840
  gamma: 0.0            # weights do not influence future states: a contextual bandit (docs/training.md)
  gae_lambda: 0.95
  lr: 0.003
  lr_schedule: constant
  epochs: 3             # 3 epochs x 4 minibatches, hidden 32, measured on paper-8 against other splits:
  minibatches: 4        # 2 x 4 trailed it early (seeds 0, 1), 2 x 2 and 1 x 8 stalled (docs/performance.md)
  clip_coef: 0.2
  value_clip: 0.2
  ent_coef: 0.001
  max_grad_norm: 0.5
  hidden: 32
  oracle_every: 25      # the amplitude oracle (logged recovery fraction only) twice per 50-step rollout, not 5 times
checkpoint_every: 10
torch_threads: 1
