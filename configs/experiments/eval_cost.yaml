# Cost of one evaluation cell and training throughput for sizing configs/experiments/comparison.yaml:
# every fixed policy and one run of each kind of learned policy (short training: the evaluation cost does
# not depend on it) on the four presets, one scenario (dryden 6 m/s) under hold and drift, 20 episodes +
# 1 refined episode per cell, as comparison.yaml evaluates them.
#   marl-vaa compare --config configs/experiments/eval_cost.yaml --out out/eval_cost --no-progress \
#       --presets paper-8,paper-16,realistic-8,realistic-16
# The [eval] log lines give each cell's seconds (also eval_seconds in out/eval_cost/cells/*/*.json), the
# trainer's lines each run's env-steps/s. ~20 min on 2 cores.
name: eval_cost
algos: []
variants:
  mappo_phasor: {algo: mappo, env: {shared: phasor}, train: {total_env_steps: 16000}}
  ppo_la_flat: {algo: ppo_la, train: {total_env_steps: 16000}}
  ppo_la_shared: {config: ppo_la_shared, train: {total_env_steps: 16000}}
  sb3_sac:
    algo: sac
    config: {paper-8: sac-paper-8, paper-16: sac-paper-16, realistic-8: sac-paper-8, realistic-16: sac-paper-16}
    train: {total_env_steps: 2000}
fixed_policies: [static, phase_rule, consensus_rule, kalman_rule, kalman_consensus_rule, oracle, clairvoyant]
presets: [paper-8, paper-16, realistic-8, realistic-16]
seeds: [0]
torch_threads: 1
train_env:
  motion: hold
  reward: db
  info_oracle: false
  wind: random
  wind_params:
    types: [constant, shear, paper_turbulence, dryden, gust]
    speed_range: [2.0, 10.0]
    type_params: {dryden: {intensity: moderate}}
eval:
  episodes: 20
  winds: [dryden]
  speeds: [6.0]
  motions: [hold, drift]
  refined_episodes: 1
paper_values: {swarms: 0}
