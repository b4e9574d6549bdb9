# ppo_la on paper-8: moderate Dryden turbulence, position hold (the headline training scenario).
# Train: marl-vaa train --config configs/ppo_la-paper-8.yaml
algo: ppo_la
seed: 0
run_dir: runs/ppo_la-{preset}-s{seed}   # filled in from env.preset and seed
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
  lr: 0.001
  lr_schedule: kl_adaptive   # the joint 8/16-dim Beta moves fast: keep KL near target_kl
  target_kl: 0.02
  epochs: 5             # 5 x 1, the KL-adaptive step size growing to keep KL near target_kl: on paper-8 by 128k env steps
  minibatches: 1        # 0.2 dB below 10 x 1 (D 0.61 vs 0.81 dB) in half its wall time (docs/performance.md)
  clip_coef: 0.2
  value_clip: 0.2
  ent_coef: 0.001
  max_grad_norm: 0.5
  hidden: 64            # hidden 32 learnt ~0.8 dB less on paper-8 by 128k env steps (D 0.04 vs 0.81 dB; docs/performance.md)
  oracle_every: 25      # the amplitude oracle (logged recovery fraction only) twice per 50-step rollout, not 5 times
checkpoint_every: 10
torch_threads: 1
