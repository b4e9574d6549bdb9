name: drift
algos: []
fixed_policies:
- static
- phase_rule
- kalman_rule
- consensus_rule
- kalman_consensus_rule
- oracle
presets:
- realistic-8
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
variants:
  mappo_hold:
    algo: mappo
    train:
      total_env_steps: 192000
      max_wall_time_s: 3600
  mappo_mixed:
    algo: mappo
    env:
      motion: mixed
      displacement_frame: swarm
    train:
      total_env_steps: 192000
      max_wall_time_s: 3600
  mappo_phasor_hold:
    algo: mappo
    env:
      shared: phasor
    train:
      total_env_steps: 192000
      max_wall_time_s: 3600
  mappo_phasor_mixed:
    algo: mappo
    env:
      shared: phasor
      motion: mixed
      displacement_frame: swarm
    train:
      total_env_steps: 192000
      max_wall_time_s: 3600
  ppo_la_shared_hold:
    config: ppo_la_shared
    train:
      total_env_steps: 192000
      max_wall_time_s: 3600
  ppo_la_shared_mixed:
    config: ppo_la_shared
    env:
      motion: mixed
      displacement_frame: swarm
    train:
      total_env_steps: 192000
      max_wall_time_s: 3600
  mappo_mixed_tuned:
    algo: mappo
    env:
      motion: mixed
      displacement_frame: swarm
    train: &id001
      total_env_steps: 400000
      max_wall_time_s: 7200
      hidden: 64
      lr: 0.001
      action_margin: 0.1
      sidelobe_weight_schedule: &id002
      - - 100000
        - 1.0
      - - 200000
        - 0.0
  mappo_phasor_mixed_tuned:
    algo: mappo
    env:
      shared: phasor
      motion: mixed
      displacement_frame: swarm
    train: *id001
  mappo_mixed_aux:
    algo: mappo
    env:
      motion: mixed
      displacement_frame: swarm
    train: &id003
      total_env_steps: 400000
      max_wall_time_s: 7200
      hidden: 64
      lr: 0.001
      action_margin: 0.1
      sidelobe_weight_schedule: *id002
      aux_phasor: 0.5
  mappo_phasor_mixed_aux:
    algo: mappo
    env:
      shared: phasor
      motion: mixed
      displacement_frame: swarm
    train: *id003
  mappo_phasor_mixed_aux_estimate:
    algo: mappo
    env:
      shared: phasor
      motion: mixed
      displacement_frame: swarm
    train:
      total_env_steps: 400000
      max_wall_time_s: 7200
      hidden: 64
      lr: 0.001
      action_margin: 0.1
      sidelobe_weight_schedule: *id002
      aux_phasor: 0.5
      aux_phasor_frame: estimate
eval:
  episodes: 20
  winds:
  - constant
  - shear
  - dryden
  - schedule
  speeds:
  - 3.0
  - 6.0
  - 9.0
  motions:
  - hold
  - drift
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
paper_values:
  swarms: 0
