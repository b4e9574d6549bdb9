# The training study of docs/training.md: every learner trained on its config's own scenario (moderate
# Dryden turbulence on a 5 m/s mean wind, position hold: the env block of configs/<algo>-<preset>.yaml), 3
# seeds, budgets in env steps, and evaluated beside the fixed policies on the same 20 held-out episodes of
# that one scenario. Unlike comparison.yaml and paper.yaml (randomised training wind, a grid of evaluation
# winds) it answers how each learner learns, with learning curves; results.md answers which policy is best.
#
# Build the page (trains what is missing, reuses finished runs and evaluated cells, resumes after an
# interruption; two workers, one per swarm size, then one pass that writes the page):
#   python -m train.training_report --out out/training --presets paper-8 &
#   python -m train.training_report --out out/training --presets paper-16
#   wait; python -m train.training_report --out out/training
# (or the last command alone: the same numbers, about twice the wall time). `marl-vaa compare --config
# configs/experiments/training.yaml --out out/training` trains and evaluates the same runs and cells.
#
# beamgrad is the model-based learner (MAPPO's actor trained by the beam model's gradient, told the true
# positions of the hold in training), beside the model-free ones as a reference.
#
# Budgets: the recurrent learners and beamgrad 192,000 env steps (120 updates of 32 envs x 50 steps: the shared-parameter
# PPO-LA is at recovery ~0.85-0.89 there, docs/training.md), the SB3 baselines fewer (their env-steps/s is
# 2-10x lower on this machine: 64,000 for PPO, 32,000 for DDPG and SAC, 16,000 for DQN). max_wall_time_s is
# only a safety cap: a run it stops is marked on the page.
name: training
algos: [mappo, ppo_la, ppo, ddpg, sac, dqn, beamgrad]
fixed_policies: [static, phase_rule, oracle]
presets: [paper-8, paper-16]
seeds: [0, 1, 2]
torch_threads: 1
train_env:                       # the base configs' scenario, written out so the evaluation cell is the same
  motion: hold
  reward: db
  info_oracle: false             # the recurrent trainer samples the oracle every train.oracle_every steps
  wind: dryden
  wind_speed: 5.0
  wind_params: {intensity: moderate}
train_budget:                    # merged into the train block of configs/<algo>-<preset>.yaml
  mappo: {total_env_steps: 192000, max_wall_time_s: 1800}
  ppo_la: {total_env_steps: 192000, max_wall_time_s: 1800}
  ppo: {total_env_steps: 64000, max_wall_time_s: 1800}
  ddpg: {total_env_steps: 32000, max_wall_time_s: 1800}
  sac: {total_env_steps: 32000, max_wall_time_s: 1800}
  dqn: {total_env_steps: 16000, max_wall_time_s: 1800}
  beamgrad: {total_env_steps: 192000, max_wall_time_s: 1800}   # model-based: trained through the beam model
variants:
  ppo_la_shared:                 # the centralised shared-parameter actor (configs/ppo_la_shared-<preset>.yaml)
    algo: ppo_la
    config: ppo_la_shared
    train: {total_env_steps: 192000, max_wall_time_s: 1800}
eval:
  episodes: 20
  winds: [dryden]
  speeds: [5.0]
  refined_episodes: 5            # refined / held-out M at the last step of the first 5 episodes
  wind_params:
    dryden: {intensity: moderate}
