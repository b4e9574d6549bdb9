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
# Run it as workers on disjoint presets at the same time (one torch thread each; --reverse lets a second worker
# share one preset, walking its runs and cells last-first), then one pass that reuses everything, adds the
# cross-size cells and figures and writes the report:
#   marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison --presets realistic-8,paper-8 &
#   marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison --presets realistic-16,paper-16 &
#   marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison --presets realistic-16,paper-16 --reverse
#   wait; marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison
# Resumable: rerun after an interruption (across several sittings); finished runs and cells are reused,
# unfinished recurrent runs resume from their checkpoint; a changed config for a finished run is refused.
# To carry the progress to a later sitting or another machine, only the files listed by
#   marl-vaa compare --config configs/experiments/comparison.yaml --out out/comparison --resumable-files
# are needed (pipe them to `tar -T -`, or to `git add -f --pathspec-from-file=-` to keep them in a repository).
# `marl-vaa compare --config configs/experiments/comparison.yaml --plan` lists the 140 runs and the cells.
#
# Cost, measured by the published run (docs/results.md; the report's first paragraph and its training-budgets
# table) on this 2-core machine with 2-5 processes at once: 140 training runs, 43857 s of process time (MAPPO and
# PPO-LA 47-565 s per run, mappo_phasor_prior 1273-1594 s at 8 UAVs and 2245-3131 s at 16, SB3 70-185 s); 4552
# evaluation cells, 28667 s (most cells 3-11 s, the clairvoyant's at realistic-16 about 2.5 min each, as the worker
# logs print); the final pass 591 s. About 20 process-hours,
# spread over several sittings that resumed one another.
# With a cluster (marl-vaa compare --executor ray --address auto), raise the realistic headline budgets
# (train.total_env_steps, toward the 2M of configs/mappo-realistic-8.yaml), the SB3 budgets (undertrained
# here), the ablations' budgets and seeds, and the paper learners' budgets; that is a changed config: use
# another --out.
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
    train: &mappo_budget {total_env_steps: 192000, max_wall_time_s: 3600}   # 120 updates of 32 envs x 50 steps
    preset_train: &paper_budget {paper-8: {total_env_steps: 96000}, paper-16: {total_env_steps: 96000}}   # 60 updates
  mappo_phasor:                  # plus the swarm's mean phasor (exact mean in training)
    algo: mappo
    env: {shared: phasor}
    seeds: *headline_seeds
    train: *mappo_budget
    preset_train: *paper_budget
  ppo_la_flat:                   # the paper's centralised PPO-LA (configs/ppo_la-<preset>.yaml)
    algo: ppo_la
    seeds: *headline_seeds
    train: &ppo_la_budget {total_env_steps: 192000, max_wall_time_s: 3600}   # the same env steps as MAPPO
    preset_train: *paper_budget
  ppo_la_shared:                 # one per-UAV head + a mean-pooled swarm summary
    config: ppo_la_shared        # configs/ppo_la_shared-<preset>.yaml
    seeds: *headline_seeds
    train: *ppo_la_budget
    preset_train: *paper_budget
  # the two MAPPO recipes with the settings that trained best on the interval-scored presets (docs/training.md:
  # hidden 64, lr 0.001, weights of exactly 0 reachable, M's weight annealed from 1 to 0 between 100k and 200k
  # env steps), at about twice the headline budget; realistic presets, seeds 0-2
  mappo_centroid_tuned:
    algo: mappo
    presets: [realistic-8, realistic-16]
    train: &tuned {total_env_steps: 400000, max_wall_time_s: 7200, hidden: 64, lr: 0.001, action_margin: 0.1,
                   sidelobe_weight_schedule: [[100000, 1.0], [200000, 0.0]]}
  mappo_phasor_tuned:
    algo: mappo
    env: {shared: phasor}
    presets: [realistic-8, realistic-16]
    train: *tuned
  # the best phasor learner of docs/training.md: a separate recurrent predictor of the mean phasor (the auxiliary
  # regression), the actor's Beta centred on the rule's weight from that prediction, both phase frames, the
  # predictor frozen at half the budget; 400k env steps at 8 UAVs, 800k at 16 (its own aux weight and standardised
  # inputs there, as trained in docs/training.md); realistic presets, seeds 0-2
  mappo_phasor_prior:
    algo: mappo
    env: {shared: phasor, phase_frame: both}
    presets: [realistic-8, realistic-16]
    train: {total_env_steps: 400000, max_wall_time_s: 36000, hidden: 64, lr: 0.001, action_margin: 0.1,
            sidelobe_weight_schedule: [[100000, 1.0], [200000, 0.0]], aux_phasor: 0.5, aux_phasor_frame: estimate,
            aux_phasor_net: predictor, actor_prior: prediction, aux_phasor_until: 200000}
    preset_train: {realistic-16: {total_env_steps: 800000, aux_phasor: 2.0, obs_norm: true, aux_phasor_until: 400000}}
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
  # ablations at realistic-8 only, at mappo_centroid's budget and seeds 0-2: what memory buys, whether the wind estimate is used
  mappo_mlp:
    algo: mappo
    presets: [realistic-8]
    train: {recurrent: false, total_env_steps: 192000, max_wall_time_s: 3600}   # mappo_centroid's budget
  mappo_no_wind:
    algo: mappo
    presets: [realistic-8]
    train: {wind_input: zeros, total_env_steps: 192000, max_wall_time_s: 3600}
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
    policies: [mappo_phasor, mappo_phasor_prior, consensus_rule, kalman_consensus_rule]
    references: [ppo_la_flat, ppo_la_shared, oracle, clairvoyant]
    presets: [realistic-8, realistic-16]
paper_values: {swarms: 20, seed: 2025}
