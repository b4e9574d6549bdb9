# The paper's geometry (Sun et al. 2025, Section V: 8 UAVs in a 50 x 50 x 50 m airspace at 30..50 m,
# 3 GHz, d_min 0.5 m, 100 s in 0.5 s steps, BS 300 m away on the ground) with what a real link and real
# receivers see (docs/model.md, section 7): moderate Dryden turbulence on a 5 m/s mean wind,
# multirotors in position hold, the beam scored as the mean over the 0.5 s the weights are held, and
# RTK-GNSS-like estimates (1 cm white + 1 cm Gauss-Markov bias with a 30 s correlation time per axis,
# 0.05 m/s velocity noise) and a shared wind estimate with 0.5 m/s / 0.1 rad white noise and bias.
# M is measured at the decision instant and at the end of the hold (sidelobe_substeps: 1; cost).
n_uavs: 8
wavelength: 0.1
x_range: [0.0, 50.0]
y_range: [0.0, 50.0]
z_range: [30.0, 50.0]
d_min: 0.5
bs_position: [325.0, 25.0, 0.0]
dt: 0.5
max_cycles: 200
wind: dryden
wind_speed: 5.0
wind_direction: 0.0
wind_params: {intensity: moderate}
motion: hold
observation: local
reward: ratio
beam_timing: interval
beam_substeps: 5
sidelobe_substeps: 1
obs_delay_steps: 0
observe_velocity: true
position_noise: 0.01
position_bias_sigma: 0.01
position_bias_tau: 30.0
velocity_noise: 0.05
wind_speed_noise: 0.5
wind_direction_noise: 0.1
wind_speed_bias_sigma: 0.5
wind_direction_bias_sigma: 0.1
wind_bias_tau: 60.0
shared: centroid
