# The earlier paper-setting comparison of docs/results_paper.md: every algorithm on paper-8 and paper-16, 3 training seeds,
# randomised training wind, evaluation on 5 wind types x 3 speeds, generalisation questions.
#
# Run it as two workers, one per swarm size, at the same time (one torch thread each: on 2 cores this
# gets ~1.4x the throughput of one process with 2 threads), then one pass that reuses everything,
# adds the cross-size cells and figures and writes the report:
#   marl-vaa compare --config configs/experiments/paper.yaml --out out/paper --presets paper-8 &
#   marl-vaa compare --config configs/experiments/paper.yaml --out out/paper --presets paper-16
#   wait; marl-vaa compare --config configs/experiments/paper.yaml --out out/paper
# (or simply the last command alone: the same numbers, about 1.4x slower). Resumable: rerun after an
# interruption; finished runs and evaluated cells are reused.
#
# Budgets are in env steps, so the same config gives the same policies whatever the load on the machine
# (max_wall_time_s is only a safety cap; the report lists steps and wall time of every run). They were
# sized to finish in about 1.6 h on 2 cores (two workers), so that the whole experiment runs in one
# sitting on a 2-core machine; docs/training.md shows that longer training helps PPO-LA most. Estimate per worker, measured
# single-thread rates with both workers running (MAPPO ~310-500, PPO-LA ~830-1000 env-steps/s):
# - training: 3 seeds x (MAPPO ~260-410 s + PPO-LA ~260-310 s + 4 SB3 baselines x ~80 s) ~ 40-52 min;
#   the paper-8 worker also trains the cross-wind runs (2 winds x 2 seeds MAPPO, ~17 min).
# - main evaluation: (6 algos x 3 seeds + 3 fixed) = 21 policies x 15 scenarios = 315 cells; the oracle is
#   solved once per scenario (evaluate.reference_trace) and shared by all 21 policies, so a cell costs
#   ~1.8 s (20 episodes) + ~2.5-3.5 s (1 refined episode, measured with the earlier dense refined search;
#   the current one is about 20x faster) ~ 25-30 min per preset.
# - noise: 4 scenarios x 7 policy instances; cross-wind 20 cells; paper values 20 swarms: ~6 min.
# - final pass: cross-size 30 cells, episode traces for the figures, report: ~8 min.
name: paper
algos: [mappo, ppo_la, ppo, ddpg, sac, dqn]
fixed_policies: [static, phase_rule, oracle]
presets: [paper-8, paper-16]
seeds: [0, 1, 2]
torch_threads: 1                 # two workers share the 2 cores (see above)
train_env:                       # randomised wind: type and speed drawn per episode
  motion: hold
  reward: db
  info_oracle: false             # the recurrent trainer samples the oracle every train.oracle_every steps
  wind: random
  wind_params:
    types: [constant, shear, paper_turbulence, dryden, gust]
    speed_range: [2.0, 10.0]
    type_params: {dryden: {intensity: moderate}}
train_budget:                    # merged into the train block of configs/<algo>-<preset>.yaml
  mappo: {total_env_steps: 128000, max_wall_time_s: 1200}   # 80 updates of 32 envs x 50 steps
  ppo_la: {total_env_steps: 256000, max_wall_time_s: 1200}  # 160 updates
  ppo: {total_env_steps: 50000, max_wall_time_s: 900}
  ddpg: {total_env_steps: 30000, max_wall_time_s: 900}
  sac: {total_env_steps: 30000, max_wall_time_s: 900}
  dqn: {total_env_steps: 12000, max_wall_time_s: 900}
eval:
  episodes: 20
  winds: [constant, shear, paper_turbulence, dryden, schedule]
  speeds: [3.0, 6.0, 9.0]
  refined_episodes: 1            # refined / held-out M on the first episode of each cell (45 swarms per policy and size)
  wind_params:
    dryden: {intensity: moderate}
    schedule: {segments: [[0.0, constant], [33.0, shear], [66.0, dryden, {intensity: moderate}]]}
generalisation:
  wind: dryden                   # reference scenario for noise; cross-size / cross-wind use every wind at speed
  speed: 6.0
  cross_size: true               # MAPPO trained on 8 run on 16 and the reverse
  cross_wind: {winds: [dryden, shear], presets: [paper-8], seeds: [0, 1]}
  noise: {position_noise: [0.0, 0.01, 0.02], wind_speed_noise: [0.0, 1.0]}
  noise_policies: [mappo, ppo_la, phase_rule]
paper_values: {swarms: 20, seed: 2025}
