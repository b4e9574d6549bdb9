# beamgrad on realistic-16: MAPPO's decentralised LSTM actor trained by the gradient of the beam model (model-based:
# told the beam model and, in training, the true positions of the hold; marl_vaa/algos/beam_gradient.py).
# Train: marl-vaa train --config configs/beamgrad-realistic-16.yaml
algo: beamgrad
seed: 0
run_dir: runs/beamgrad-{preset}-s{seed}   # filled in from env.preset and seed
env:
  preset: realistic-16
  reward: db            # D_dB - M_dB - p0, the same reward as the MAPPO configs
  info_oracle: false    # the trainer samples the oracle every train.oracle_every steps instead
train:
  num_envs: 32
  rollout_steps: 50
  bptt_chunk: 10        # one gradient step per 10 steps of the 32 envs (5 s of memory in the gradient)
  total_env_steps: 200000
  max_wall_time_s: 1800
  lr: 0.01              # 0.001: training D did not move in a 32k-env-step run on realistic-8
  lr_schedule: linear   # to 0 at total_env_steps: the beam gradient stays noisy (noisy estimates)
  max_grad_norm: 1.0
  hidden: 32            # the MAPPO configs' width
checkpoint_every: 10
torch_threads: 1
