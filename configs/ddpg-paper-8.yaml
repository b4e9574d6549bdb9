# Stable-Baselines3 ddpg (no LSTM) on the centralised env over the batched core, paper-8,
# moderate Dryden turbulence, position hold. Train: marl-vaa train --config configs/ddpg-paper-8.yaml
algo: ddpg
seed: 0
run_dir: runs/ddpg-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: paper-8
  wind: dryden
  wind_speed: 5.0
  wind_params: {intensity: moderate}
  motion: hold
  reward: db
  info_oracle: false
train:
  num_envs: 16
  total_env_steps: 200000
  max_wall_time_s: 840
  gamma: 0.0
checkpoint_every: 10
torch_threads: 1
