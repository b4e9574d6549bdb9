name: comparison
algos: []
fixed_policies:
- static
- phase_rule
- consensus_rule
- kalman_rule
- kalman_consensus_rule
- oracle
- clairvoyant
fixed_presets:
  clairvoyant:
  - realistic-8
  - realistic-16
presets:
- paper-8
- paper-16
- realistic-8
- realistic-16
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
  mappo_centroid:
    algo: mappo
    seeds: &id001
      paper-8:
      - 0
      - 1
      - 2
      paper-16:
      - 0
      - 1
      - 2
      realistic-8:
      - 0
      - 1
      - 2
      - 3
      - 4
      realistic-16:
      - 0
      - 1
      - 2
      - 3
      - 4
    train: &id002
      total_env_steps: 192000
      max_wall_time_s: 3600
    preset_train: &id003
      paper-8:
        total_env_steps: 96000
      paper-16:
        total_env_steps: 96000
  mappo_phasor:
    algo: mappo
    env:
      shared: phasor
    seeds: *id001
    train: *id002
    preset_train: *id003
  ppo_la_flat:
    algo: ppo_la
    seeds: *id001
    train: &id004
      total_env_steps: 192000
      max_wall_time_s: 3600
    preset_train: *id003
  ppo_la_shared:
    config: ppo_la_shared
    seeds: *id001
    train: *id004
    preset_train: *id003
  mappo_centroid_tuned:
    algo: mappo
    presets:
    - realistic-8
    - realistic-16
    train: &id005
      total_env_steps: 400000
      max_wall_time_s: 7200
      hidden: 64
      lr: 0.001
      action_margin: 0.1
      sidelobe_weight_schedule:
      - - 100000
        - 1.0
      - - 200000
        - 0.0
  mappo_phasor_tuned:
    algo: mappo
    env:
      shared: phasor
    presets:
    - realistic-8
    - realistic-16
    train: *id005
  mappo_phasor_prior:
    algo: mappo
    env:
      shared: phasor
      phase_frame: both
    presets:
    - realistic-8
    - realistic-16
    train:
      total_env_steps: 400000
      max_wall_time_s: 36000
      hidden: 64
      lr: 0.001
      action_margin: 0.1
      sidelobe_weight_schedule:
      - - 100000
        - 1.0
      - - 200000
        - 0.0
      aux_phasor: 0.5
      aux_phasor_frame: estimate
      aux_phasor_net: predictor
      actor_prior: prediction
      aux_phasor_until: 200000
    preset_train:
      realistic-16:
        total_env_steps: 800000
        aux_phasor: 2.0
        obs_norm: true
        aux_phasor_until: 400000
  sb3_ppo:
    algo: ppo
    config:
      paper-8: ppo-paper-8
      paper-16: ppo-paper-16
      realistic-8: ppo-paper-8
      realistic-16: ppo-paper-16
    train:
      total_env_steps: 50000
      max_wall_time_s: 900
  sb3_ddpg:
    algo: ddpg
    config:
      paper-8: ddpg-paper-8
      paper-16: ddpg-paper-16
      realistic-8: ddpg-paper-8
      realistic-16: ddpg-paper-16
    train:
      total_env_steps: 30000
      max_wall_time_s: 900
  sb3_sac:
    algo: sac
    config:
      paper-8: sac-paper-8
      paper-16: sac-paper-16
      realistic-8: sac-paper-8
      realistic-16: sac-paper-16
    train:
      total_env_steps: 30000
      max_wall_time_s: 900
  sb3_dqn:
    algo: dqn
    config:
      paper-8: dqn-paper-8
      paper-16: dqn-paper-16
      realistic-8: dqn-paper-8
      realistic-16: dqn-paper-16
    train:
      total_env_steps: 12000
      max_wall_time_s: 900
  mappo_mlp:
    algo: mappo
    presets:
    - realistic-8
    train:
      recurrent: false
      total_env_steps: 192000
      max_wall_time_s: 3600
  mappo_no_wind:
    algo: mappo
    presets:
    - realistic-8
    train:
      wind_input: zeros
      total_env_steps: 192000
      max_wall_time_s: 3600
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
generalisation:
  wind: dryden
  speed: 6.0
  motion: hold
  cross_size:
  - - paper-8
    - paper-16
  - - realistic-8
    - realistic-16
  cross_size_policies:
  - mappo_centroid
  - mappo_phasor
  cross_wind:
    policy: mappo_centroid
    winds:
    - dryden
    - shear
    presets:
    - realistic-8
    seeds:
    - 0
    - 1
  noise:
    position_noise:
    - 0.0
    - 0.01
    - 0.02
    position_bias_sigma:
    - 0.0
    - 0.01
    - 0.02
    obs_delay_steps:
    - 0
    - 1
    - 2
  noise_policies:
  - mappo_centroid
  - mappo_phasor
  - ppo_la_shared
  - phase_rule
  - kalman_rule
  - consensus_rule
  consensus:
    rounds:
    - 0
    - 1
    - 2
    - 5
    - exact
    comm_range:
    - 25.0
    - 40.0
    policies:
    - mappo_phasor
    - mappo_phasor_prior
    - consensus_rule
    - kalman_consensus_rule
    references:
    - ppo_la_flat
    - ppo_la_shared
    - oracle
    - clairvoyant
    presets:
    - realistic-8
    - realistic-16
paper_values:
  swarms: 20
  seed: 2025
