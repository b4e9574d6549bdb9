name: training
algos:
- mappo
- ppo_la
- ppo
- ddpg
- sac
- dqn
- beamgrad
fixed_policies:
- static
- phase_rule
- oracle
presets:
- paper-8
- paper-16
seeds:
- 0
- 1
- 2
torch_threads: 1
train_env:
  motion: hold
  reward: db
  info_oracle: false
  wind: dryden
  wind_speed: 5.0
  wind_params:
    intensity: moderate
train_budget:
  mappo:
    total_env_steps: 192000
    max_wall_time_s: 1800
  ppo_la:
    total_env_steps: 192000
    max_wall_time_s: 1800
  ppo:
    total_env_steps: 64000
    max_wall_time_s: 1800
  ddpg:
    total_env_steps: 32000
    max_wall_time_s: 1800
  sac:
    total_env_steps: 32000
    max_wall_time_s: 1800
  dqn:
    total_env_steps: 16000
    max_wall_time_s: 1800
  beamgrad:
    total_env_steps: 192000
    max_wall_time_s: 1800
variants:
  ppo_la_shared:
    algo: ppo_la
    config: ppo_la_shared
    train:
      total_env_steps: 192000
      max_wall_time_s: 1800
eval:
  episodes: 20
  winds:
  - dryden
  speeds:
  - 5.0
  refined_episodes: 5
  wind_params:
    dryden:
      intensity: moderate
