name: paper
algos:
- mappo
- ppo_la
- ppo
- ddpg
- sac
- dqn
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
  wind: random
  wind_params:
    types:
    - constant
    - shear
    - paper_turbulence
    - dryden
    - gust
    speed_range:
    - 2.0
    - 10.0
    type_params:
      dryden:
        intensity: moderate
train_budget:
  mappo:
    total_env_steps: 128000
    max_wall_time_s: 1200
  ppo_la:
    total_env_steps: 256000
    max_wall_time_s: 1200
  ppo:
    total_env_steps: 50000
    max_wall_time_s: 900
  ddpg:
    total_env_steps: 30000
    max_wall_time_s: 900
  sac:
    total_env_steps: 30000
    max_wall_time_s: 900
  dqn:
    total_env_steps: 12000
    max_wall_time_s: 900
eval:
  episodes: 20
  winds:
  - constant
  - shear
  - paper_turbulence
  - dryden
  - schedule
  speeds:
  - 3.0
  - 6.0
  - 9.0
  refined_episodes: 1
  wind_params:
    dryden:
      intensity: moderate
    schedule:
      segments:
      - - 0.0
        - constant
      - - 33.0
        - shear
      - - 66.0
        - dryden
        - intensity: moderate
generalisation:
  wind: dryden
  speed: 6.0
  cross_size: true
  cross_wind:
    winds:
    - dryden
    - shear
    presets:
    - paper-8
    seeds:
    - 0
    - 1
  noise:
    position_noise:
    - 0.0
    - 0.01
    - 0.02
    wind_speed_noise:
    - 0.0
    - 1.0
  noise_policies:
  - mappo
  - ppo_la
  - phase_rule
paper_values:
  swarms: 20
  seed: 2025
