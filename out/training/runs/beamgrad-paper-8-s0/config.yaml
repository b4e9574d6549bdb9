algo: beamgrad
seed: 0
run_dir: out/training/runs/beamgrad-paper-8-s0
env:
  preset: paper-8
  info_oracle: false
  motion: hold
  reward: db
  wind: dryden
  wind_speed: 5.0
  wind_params:
    intensity: moderate
train:
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10
  total_env_steps: 192000
  max_wall_time_s: 1800
  lr: 0.01
  lr_schedule: linear
  max_grad_norm: 1.0
  hidden: 32
checkpoint_every: 10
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
  wind: dryden
  wind_speed: 5.0
  wind_direction: 0.0
  wind_params:
    intensity: moderate
  motion: hold
  motion_params: {}
  observation: local
  agent_id: false
  position_noise: 0.0
  wind_speed_noise: 0.0
  wind_direction_noise: 0.0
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
  beam_timing: decision
  beam_substeps: 5
  sidelobe_substeps: null
  obs_delay_steps: 0
  observe_velocity: false
  observe_filter: false
  displacement_frame: start
  velocity_noise: 0.0
  position_bias_sigma: 0.0
  position_bias_tau: 30.0
  wind_speed_bias_sigma: 0.0
  wind_direction_bias_sigma: 0.0
  wind_bias_tau: 60.0
  shared: centroid
  consensus_rounds: null
  comm_range: 100.0
  device: cpu
  dtype: float32
  sidelobe_kernel: eager
train_resolved:
  num_envs: 32
  rollout_steps: 50
  total_env_steps: 192000
  max_wall_time_s: 1800
  bptt_chunk: 10
  lr: 0.01
  lr_schedule: linear
  max_grad_norm: 1.0
  hidden: 32
  recurrent: true
  window: 0
  action_margin: 0.0
  wind_input: observed
  oracle_every: 25
  wiring: mappo
