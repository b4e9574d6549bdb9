# The comparison on both problem settings: the paper's (paper-8, paper-16: the beam scored at the decision
# instant, exact estimates) and the realistic one (realistic-8, realistic-16: the beam scored over the
# 0.5 s hold, RTK-like noisy estimates; docs/model.md, section 7). Every policy is evaluated under position
# hold and under drift (the paper's motion assumption), on the same 20 held-out episodes per cell.
# Learned policies are variants (algorithm + base config + env / train overrides), so that each has its
# own seeds: 5 for the realistic setting's headline learners (MAPPO with the shared centroid and with the
# shared phasor, PPO-LA with the flat and with the shared-parameter actor), 3 everywhere else. The SB3
# baselines reuse the paper presets' hyperparameter files on the realistic presets (their env block is
# replaced by the preset + train_env anyway). Ablations (no LSTM, no wind estimate) at realistic-8 only.
#
# Run it as two workers of about equal load at the same time (one torch thread each), then one pass that
# reuses everything, adds the cross-size cells and figures and writes the report:
#   marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison --presets realistic-8,paper-16 &
#   marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison --presets realistic-16,paper-8
#   wait; marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison
# Resumable: rerun after an interruption (across several sittings); finished runs and cells are reused,
# unfinished recurrent runs resume from their checkpoint; a changed config for a finished run is refused.
# `marl-vaa compare --config configs/experiments/comparison.yaml --plan` lists the 142 runs and the cells.
#
# Evaluation cost per cell (20 episodes + 1 refined episode, one thread), measured on this 2-core machine
# under a load average of ~4.5 (other jobs running; an idle core is faster) with
#   marl-vaa compare --config <the config below with eval.winds [dryden], eval.speeds [6.0]> --presets ...
# on 2026-12-14 (dryden 6 m/s; hold / drift, s):
#   paper-8      learned and rules 1.6-2.1 / 3.4-4.1, oracle 3.2 / 4.8, clairvoyant 22 / 26
#   paper-16     learned and rules 1.7-2.3 / 4.0-5.0, oracle 3.7 / 5.9, clairvoyant 36 / 40
#   realistic-8  learned and rules 2.5-3.5 / 3.3-4.2, oracle 4.3 / 5.4, clairvoyant 44 / 50
#   realistic-16 learned and rules 2.4-3.4 / 3.3-3.9
# Main grid: 4 winds x 3 speeds x 2 motions = 24 scenarios per preset. Policy instances per preset:
# realistic-8 44 (4 x 5 headline + 4 x 3 SB3 + 2 x 3 ablations + 6 fixed) + clairvoyant, realistic-16 38 +
# clairvoyant, paper 30 + clairvoyant. Estimated evaluation per worker: realistic ~75-90 min (clairvoyant
# ~20 min of it), paper ~45-60 min, generalisation (noise, delay, consensus, cross-wind) ~15 min; final pass
# (cross-size, traces, figures) ~20 min.
# Training, budgets in env steps (reproducible; max_wall_time_s is only a safety cap), at the rates of
# docs/training.md and paper.yaml (realistic-8 MAPPO ~450-700 env-steps/s, paper MAPPO ~310-500, PPO-LA
# ~830-1000): realistic headline 20 runs x 144k steps per preset (~1.3-2 h at 8 UAVs, ~2-2.5 h at 16),
# paper learners 12 runs (~45 min per preset), SB3 12 short runs per preset (~15-20 min).
# Whole experiment: about 5.5-6.5 h wall for the two workers plus the final pass on 2 cores (~12 core-hours).
# With a cluster (marl-vaa compare --executor ray --address auto), raise the realistic headline budgets
# (train.total_env_steps, toward the 2M of configs/mappo-realistic-8.yaml), the SB3 budgets (undertrained
# here) and the ablations' budgets and seeds; that is a changed config: use another --out.
name: comparison
algos: []
fixed_policies: [static, phase_rule, consensus_rule, kalman_rule, kalman_consensus_rule, oracle, clairvoyant]
fixed_presets: {clairvoyant: [realistic-8, realistic-16]}   # the ceiling of the realistic setting (interval scoring)
presets: [paper-8, paper-16, realistic-8, realistic-16]
seeds: [0, 1, 2]                 # the SB3 baselines and the ablations
torch_threads: 1
train_env:                       # randomised wind (type and speed drawn per episode), position hold
  motion: hold
  reward: db
  info_oracle: false             # the recurrent trainer samples the oracle every train.oracle_every steps
  wind: random
  wind_params:
    types: [constant, shear, paper_turbulence, dryden, gust]
    speed_range: [2.0, 10.0]
    type_params: {dryden: {intensity: moderate}}
variants:
  # headline learners: 5 seeds in the realistic setting, 3 in the paper's
  mappo_centroid:                # the preset's sharing: the shared phase centre (centroid) + wind estimate
    algo: mappo
    seeds: &headline_seeds {paper-8: [0, 1, 2], paper-16: [0, 1, 2], realistic-8: [0, 1, 2, 3, 4], realistic-16: [0, 1, 2, 3, 4]}
    train: &mappo_budget {total_env_steps: 144000, max_wall_time_s: 2400}   # 90 updates of 32 envs x 50 steps
    preset_train: &paper_budget {paper-8: {total_env_steps: 96000}, paper-16: {total_env_steps: 96000}}
  mappo_phasor:                  # plus the swarm's mean phasor (exact mean in training)
    algo: mappo
    env: {shared: phasor}
    seeds: *headline_seeds
    train: *mappo_budget
    preset_train: *paper_budget
  ppo_la_flat:                   # the paper's centralised PPO-LA (configs/ppo_la-<preset>.yaml)
    algo: ppo_la
    seeds: *headline_seeds
    train: &ppo_la_budget {total_env_steps: 144000, max_wall_time_s: 2400}
    preset_train: *paper_budget
  ppo_la_shared:                 # one per-UAV head + a mean-pooled swarm summary
    config: ppo_la_shared        # configs/ppo_la_shared-<preset>.yaml
    seeds: *headline_seeds
    train: *ppo_la_budget
    preset_train: *paper_budget
  # SB3 baselines: short, stated budgets (undertrained; see the report's training table)
  sb3_ppo:
    algo: ppo
    config: &sb3_ppo {paper-8: ppo-paper-8, paper-16: ppo-paper-16, realistic-8: ppo-paper-8, realistic-16: ppo-paper-16}
    train: {total_env_steps: 50000, max_wall_time_s: 900}
  sb3_ddpg:
    algo: ddpg
    config: {paper-8: ddpg-paper-8, paper-16: ddpg-paper-16, realistic-8: ddpg-paper-8, realistic-16: ddpg-paper-16}
    train: {total_env_steps: 30000, max_wall_time_s: 900}
  sb3_sac:
    algo: sac
    config: {paper-8: sac-paper-8, paper-16: sac-paper-16, realistic-8: sac-paper-8, realistic-16: sac-paper-16}
    train: {total_env_steps: 30000, max_wall_time_s: 900}
  sb3_dqn:
    algo: dqn
    config: {paper-8: dqn-paper-8, paper-16: dqn-paper-16, realistic-8: dqn-paper-8, realistic-16: dqn-paper-16}
    train: {total_env_steps: 12000, max_wall_time_s: 900}
  # ablations at realistic-8 only: what memory buys, whether the wind estimate is used
  mappo_mlp:
    algo: mappo
    presets: [realistic-8]
    train: {recurrent: false, total_env_steps: 96000, max_wall_time_s: 1800}
  mappo_no_wind:
    algo: mappo
    presets: [realistic-8]
    train: {wind_input: zeros, total_env_steps: 96000, max_wall_time_s: 1800}
eval:
  episodes: 20
  winds: [constant, shear, dryden, schedule]
  speeds: [3.0, 6.0, 9.0]
  motions: [hold, drift]         # hold: the realistic assumption; drift: the paper's (steady winds degrade the beam)
  refined_episodes: 1            # refined / held-out M on the first episode of each cell
  wind_params:
    dryden: {intensity: moderate}
    schedule: {segments: [[0.0, constant], [33.0, shear], [66.0, dryden, {intensity: moderate}]]}
generalisation:
  wind: dryden                   # reference scenario of the sweeps; cross-size / cross-wind use every wind
  speed: 6.0
  motion: hold
  cross_size: [[paper-8, paper-16], [realistic-8, realistic-16]]   # 8 -> 16 and back within each setting
  cross_size_policies: [mappo_centroid, mappo_phasor]
  cross_wind: {policy: mappo_centroid, winds: [dryden, shear], presets: [realistic-8], seeds: [0, 1]}
  noise:                         # swept one at a time from the preset's own value (realistic: 1 cm, 1 cm, 0)
    position_noise: [0.0, 0.01, 0.02]        # white position-estimate noise (m)
    position_bias_sigma: [0.0, 0.01, 0.02]   # Gauss-Markov position-estimate bias (m)
    obs_delay_steps: [0, 1, 2]               # observation age (decision steps of 0.5 s)
  noise_policies: [mappo_centroid, mappo_phasor, ppo_la_shared, phase_rule, kalman_rule, consensus_rule]
  consensus:                     # the decentralisation trade-off
    rounds: [0, 1, 2, 5, exact]
    comm_range: [25.0, 40.0]     # m: at 25 m the graph of realistic-8 is connected in ~60% of swarms, at 40 m in ~99%
    policies: [mappo_phasor, consensus_rule, kalman_consensus_rule]
    references: [ppo_la_flat, ppo_la_shared, oracle, clairvoyant]
    presets: [realistic-8, realistic-16]
paper_values: {swarms: 20, seed: 2025}
