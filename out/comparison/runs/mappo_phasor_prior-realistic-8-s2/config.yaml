algo: mappo
seed: 2
run_dir: out/comparison/runs/mappo_phasor_prior-realistic-8-s2
env:
  preset: realistic-8
  info_oracle: false
  motion: hold
  reward: db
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
  shared: phasor
  phase_frame: both
train:
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10
  total_env_steps: 400000
  max_wall_time_s: 36000
  gamma: 0.0
  gae_lambda: 0.95
  lr: 0.001
  lr_schedule: constant
  epochs: 6
  minibatches: 4
  clip_coef: 0.2
  value_clip: 0.2
  ent_coef: 0.001
  max_grad_norm: 0.5
  hidden: 64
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
checkpoint_every: 10
checkpoint_keep_every: null
torch_threads: 1
env_resolved:
  n_uavs: 8
  wavelength: 0.1
  x_range:
  - 0.0
  - 50.0
  y_range:
  - 0.0
  - 50.0
  z_range:
  - 30.0
  - 50.0
  d_min: 0.5
  bs_position:
  - 325.0
  - 25.0
  - 0.0
  dt: 0.5
  max_cycles: 200
  wind: random
  wind_speed: 5.0
  wind_direction: 0.0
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
  motion: hold
  motion_params: {}
  observation: local
  agent_id: false
  position_noise: 0.01
  wind_speed_noise: 0.5
  wind_direction_noise: 0.1
  reward: db
  sidelobe_weight: 1.0
  agent_reward: shared
  action_penalty: 1.0
  action_mode: continuous
  n_levels: 11
  sampler: fibonacci
  sampler_params:
    n_points: 4096
    antipodal: true
  mainlobe: null
  directivity_domain: sphere
  info_oracle: false
  beam_timing: interval
  beam_substeps: 5
  sidelobe_substeps: 1
  obs_delay_steps: 0
  observe_velocity: true
  observe_filter: false
  displacement_frame: start
  phase_frame: both
  velocity_noise: 0.05
  position_bias_sigma: 0.01
  position_bias_tau: 30.0
  wind_speed_bias_sigma: 0.5
  wind_direction_bias_sigma: 0.1
  wind_bias_tau: 60.0
  shared: phasor
  consensus_rounds: null
  comm_range: 100.0
  device: cpu
  dtype: float32
  sidelobe_kernel: eager
train_resolved:
  wiring: mappo
  num_envs: 32
  rollout_steps: 50
  total_env_steps: 400000
  max_wall_time_s: 36000
  gamma: 0.0
  gae_lambda: 0.95
  lr: 0.001
  lr_schedule: constant
  target_kl: 0.02
  epochs: 6
  minibatches: 4
  bptt_chunk: 10
  clip_coef: 0.2
  value_clip: 0.2
  vf_coef: 1.0
  ent_coef: 0.001
  max_grad_norm: 0.5
  huber_delta: 10.0
  hidden: 64
  value_norm: true
  adv_norm: true
  oracle_every: 10
  actor: flat
  critic: centralised
  recurrent: true
  window: 0
  action_margin: 0.1
  pool: mean
  wind_input: observed
  obs_norm: false
  aux_phasor: 0.5
  aux_phasor_frame: estimate
  aux_phasor_net: predictor
  actor_prior: prediction
  aux_phasor_until: 200000
  sidelobe_weight_schedule:
  - - 100000
    - 1.0
  - - 200000
    - 0.0
