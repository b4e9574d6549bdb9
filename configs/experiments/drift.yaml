# Learners under drift: MAPPO trained under position hold (the comparison's mappo_centroid recipe) against
# MAPPO trained on mixed motion (half the swarms of every batch drift) with the displacement and velocity
# columns taken relative to the swarm means (displacement_frame: swarm; docs/model.md, sections 6-7), both on
# realistic-8 with 3 seeds, evaluated with the hand-made rules on the comparison's grid (the same 20 held-out
# episodes per cell, hold and drift). A policy trained under hold alone meets displacement and velocity inputs
# under drift 50-500 times outside its training range (train/observation_ranges.py).
#   marl-vaa compare --config configs/experiments/drift.yaml --out out/drift
# Resumable like every experiment. mappo_hold trains exactly as comparison.yaml's mappo_centroid on
# realistic-8 (same base config, training env, budget and seeds), so its runs are the same policies;
# mappo_phasor_hold likewise is comparison.yaml's mappo_phasor (seeds 0-2 of its 5), and mappo_phasor_mixed
# is the mixed-motion recipe with the swarm's mean phasor shared, beside the rules that read that phasor;
# ppo_la_shared_hold is comparison.yaml's ppo_la_shared (the centralised shared-parameter actor, seeds 0-2)
# and ppo_la_shared_mixed the mixed-motion recipe for it. mappo_mixed_tuned / mappo_phasor_mixed_tuned are the
# two mixed-motion MAPPO recipes with the settings that trained best on the interval-scored presets (hidden 64,
# lr 0.001, action_margin 0.1, M's weight annealed from 1 to 0 between 100k and 200k env steps; docs/training.md)
# at 400k env steps; mappo_mixed_aux / mappo_phasor_mixed_aux add the auxiliary phasor target (aux_phasor 0.5,
# a training-only regression of each UAV's true phasor over the hold; docs/training.md) to those two, and
# mappo_phasor_mixed_aux_estimate rotates that target by each UAV's own shared estimate of the swarm's phase
# (aux_phasor_frame: estimate, the frame it observes) instead of the swarm's true phase.
name: drift
algos: []
fixed_policies: [static, phase_rule, kalman_rule, consensus_rule, kalman_consensus_rule, oracle]
presets: [realistic-8]
seeds: [0, 1, 2]
torch_threads: 1
train_env:                       # as comparison.yaml: randomised wind, position hold
  motion: hold
  reward: db
  info_oracle: false
  wind: random
  wind_params:
    types: [constant, shear, paper_turbulence, dryden, gust]
    speed_range: [2.0, 10.0]
    type_params: {dryden: {intensity: moderate}}
variants:
  mappo_hold:                    # comparison.yaml's mappo_centroid
    algo: mappo
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
  mappo_mixed:                   # trained on mixed motion, swarm-relative displacement and velocity
    algo: mappo
    env: {motion: mixed, displacement_frame: swarm}
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
  mappo_phasor_hold:             # comparison.yaml's mappo_phasor
    algo: mappo
    env: {shared: phasor}
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
  mappo_phasor_mixed:            # the mixed-motion recipe with the mean phasor shared
    algo: mappo
    env: {shared: phasor, motion: mixed, displacement_frame: swarm}
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
  ppo_la_shared_hold:            # comparison.yaml's ppo_la_shared
    config: ppo_la_shared
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
  ppo_la_shared_mixed:           # the mixed-motion recipe for the centralised shared-parameter actor
    config: ppo_la_shared
    env: {motion: mixed, displacement_frame: swarm}
    train: {total_env_steps: 192000, max_wall_time_s: 3600}
  mappo_mixed_tuned:             # mappo_mixed with the settings tuned on the interval-scored presets (docs/training.md)
    algo: mappo
    env: {motion: mixed, displacement_frame: swarm}
    train: &tuned
      total_env_steps: 400000
      max_wall_time_s: 7200
      hidden: 64
      lr: 0.001
      action_margin: 0.1
      sidelobe_weight_schedule: [[100000, 1.0], [200000, 0.0]]
  mappo_phasor_mixed_tuned:      # mappo_phasor_mixed with the same tuned settings
    algo: mappo
    env: {shared: phasor, motion: mixed, displacement_frame: swarm}
    train: *tuned
  mappo_mixed_aux:               # mappo_mixed_tuned with the auxiliary phasor target (docs/training.md)
    algo: mappo
    env: {motion: mixed, displacement_frame: swarm}
    train: &aux
      <<: *tuned
      aux_phasor: 0.5
  mappo_phasor_mixed_aux:        # mappo_phasor_mixed_tuned with the auxiliary phasor target
    algo: mappo
    env: {shared: phasor, motion: mixed, displacement_frame: swarm}
    train: *aux
  mappo_phasor_mixed_aux_estimate:  # mappo_phasor_mixed_aux with the target in the frame each UAV observes
    algo: mappo
    env: {shared: phasor, motion: mixed, displacement_frame: swarm}
    train:
      <<: *aux
      aux_phasor_frame: estimate
eval:
  episodes: 20
  winds: [constant, shear, dryden, schedule]
  speeds: [3.0, 6.0, 9.0]
  motions: [hold, drift]
  refined_episodes: 1
  wind_params:
    dryden: {intensity: moderate}
    schedule: {segments: [[0.0, constant], [33.0, shear], [66.0, dryden, {intensity: moderate}]]}
paper_values: {swarms: 0}
