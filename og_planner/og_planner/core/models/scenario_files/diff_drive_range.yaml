# A differential-drive robot among three range beacons (issue 17; not from the paper).
#
# Unicycle x = (x, y, theta), u = (v [m/s], omega [rad/s]) with dt = 0.05 s: the plan's
# steps are the tracker's control ticks at 20 Hz (timed mode: control_rate 20), K = 100
# steps = 5 s. ||(v, omega)|| <= 1.0, so one step moves at most 5 cm and the goal 2.24 m
# away needs at least 45 steps. Range beacons (UWB-like, sigma = 10 cm); a beacon line
# is avoided on purpose (no mirror ambiguity: issue 22 is about that).
# Noise per step: process noise of a wheeled base driving 20 steps per second
# (sigma 1.4 cm and 0.57 deg per step); initial covariance of a robot placed by hand.
name: diff_drive_range
description: "Diff-drive (unicycle, dt 0.05 s, K 100) among 3 range beacons"
motion_model: unicycle
motion_params: {dt: 0.05}
observation_model: range
horizon: 100
start_mean: [0.0, 0.0, 0.0]
goal: [2.0, 1.0]
goal_radius: 0.15
control_bound: 1.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
landmarks:
  - [1.0, -0.8]
  - [2.6, 0.4]
  - [0.4, 1.6]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.04, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
