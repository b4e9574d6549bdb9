# A quick comparison (under 15 min on 2 CPU cores): MAPPO, PPO-LA and SB3 PPO on paper-8, one seed,
# 2 wind types x 2 speeds, 5 episodes. For a first look and for checking the pipeline.
#   marl-vaa compare --config configs/experiments/quick.yaml --out out/quick
# SB3 PPO needs the baselines extra (pip install -e ".[baselines]"); without it, leave it out with
#   --set "algos=[mappo,ppo_la]" --set train_budget.ppo=null
# Estimate: training 3 x ~120 s = 6 min (budgets in env steps, so the numbers do not depend on the load); evaluation 6 policies x 4 scenarios = 24 cells x ~3 s
# (5 episodes + 1 refined episode) + noise 2 x 3 cells ~ 1.5 min; paper values 5 swarms ~ 1 min;
# figures < 1 min. Total ~ 9-10 min; measured 516 s (8 min 39 s wall for the command) on 2 cores on 2026-12-13. With one seed every ± is over evaluation episodes (marked †).
name: quick
algos: [mappo, ppo_la, ppo]
fixed_policies: [static, phase_rule, oracle]
presets: [paper-8]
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
train_budget:                    # env steps (reproducible); ~2 min each on 2 cores
  mappo: {total_env_steps: 96000, max_wall_time_s: 600}
  ppo_la: {total_env_steps: 160000, max_wall_time_s: 600}
  ppo: {total_env_steps: 80000, max_wall_time_s: 600}
eval:
  episodes: 5
  winds: [dryden, shear]
  speeds: [3.0, 8.0]
  refined_episodes: 1
generalisation:
  wind: dryden
  speed: 8.0
  noise: {position_noise: [0.0, 0.02], wind_speed_noise: [0.0, 1.0]}
paper_values: {swarms: 5}
