# The two rooms of room_two_rooms walked in K = 240 steps (issue 18 scenario library,
# hand-designed).
#
# Tests: the chance constraints over a long horizon (240 steps x 7 walls) with small
# steps (process noise 3e-5 per step), two beacons.
name: long_horizon_rooms_240
description: "The two rooms of room_two_rooms, K 240; range, 2 beacons"
motion_model: single_integrator
observation_model: range
horizon: 240
start_mean: [0.8, 0.8]
goal: [7.0, 1.8]
goal_radius: 0.1
control_bound: 0.05
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.5, 2.7]
  - [5.5, 0.3]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[3.0e-5, 0.0], [0.0, 3.0e-5]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [6.05, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 3.0], end: [6.05, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}
  - {type: wall, start: [3.0, -0.05], end: [3.0, 1.7], thickness: 0.1}
  - {type: wall, start: [3.0, 2.7], end: [3.0, 3.05], thickness: 0.1}
  - {type: wall, start: [6.0, -0.05], end: [6.0, 0.4], thickness: 0.1}
  - {type: wall, start: [6.0, 1.4], end: [6.0, 3.05], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.8, 0.8], [2.5, 2.2], [3.5, 2.2], [5.5, 0.9], [6.5, 0.9], [7.0, 1.8]]
  steps_per_segment: [69, 32, 75, 32, 32]
