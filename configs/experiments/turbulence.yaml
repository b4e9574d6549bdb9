# A turbulence-weighted training wind for MAPPO with the shared phasor (realistic-8, 3 seeds, 192k env steps):
# the comparison's training wind draws its five types uniformly, three of them without turbulence, and its
# learners end below the Kalman rules under Dryden (docs/training.md). Here the two turbulent types are drawn
# twice as often (type_weights [1, 1, 2, 2, 1]: 4 of 7 episodes turbulent instead of 2 of 5); everything else is
# comparison.yaml's mappo_phasor, and the cells (20 held-out episodes, hold) are the comparison's, so the rows of
# docs/results.md (mappo_phasor, the rules) compare with these directly.
#   marl-vaa compare --config configs/experiments/turbulence.yaml --out out/turbulence &
#   marl-vaa compare --config configs/experiments/turbulence.yaml --out out/turbulence --reverse
name: turbulence
algos: []
fixed_policies: [static, phase_rule, consensus_rule, kalman_consensus_rule, oracle]
presets: [realistic-8]
seeds: [0, 1, 2]
torch_threads: 1
train_env:                       # comparison.yaml's training env with the turbulent types weighted x2
  motion: hold
  reward: db
  info_oracle: false
  wind: random
  wind_params:
    types: [constant, shear, paper_turbulence, dryden, gust]
    type_weights: [1, 1, 2, 2, 1]
    speed_range: [2.0, 10.0]
    type_params: {dryden: {intensity: moderate}}
variants:
  mappo_phasor_turb:
    algo: mappo
    env: {shared: phasor}
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
eval:
  episodes: 20
  winds: [constant, shear, dryden, schedule]
  speeds: [3.0, 6.0, 9.0]
  refined_episodes: 1
  wind_params:
    dryden: {intensity: moderate}
    schedule: {segments: [[0.0, constant], [33.0, shear], [66.0, dryden, {intensity: moderate}]]}
paper_values: {swarms: 0}
