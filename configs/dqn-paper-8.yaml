# Stable-Baselines3 DQN with parameter sharing over UAVs through SuperSuit (the PettingZoo user's
# route), discrete weight levels, paper-8, moderate Dryden, position hold.
# Train: marl-vaa train --config configs/dqn-paper-8.yaml
algo: dqn
seed: 0
run_dir: runs/dqn-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: paper-8
  wind: dryden
  wind_speed: 5.0
  wind_params: {intensity: moderate}
  motion: hold
  reward: db
  action_mode: discrete
  n_levels: 11
  info_oracle: false
train:
  num_envs: 8
  total_env_steps: 100000
  max_wall_time_s: 840
  gamma: 0.0
checkpoint_every: 10
torch_threads: 1
