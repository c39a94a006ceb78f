# Three 2.5 m rooms in a row, doors alternating top and bottom (0.9 m), start in the
# first, goal in the last (issue 18 scenario library, hand-designed).
#
# Tests: a zig-zag through two doors in a closed building (8 walls: kappa =
# Phi^-1(1 - 0.05 / 8) = 2.50), with beacons in the corners.
name: room_three_rooms
description: "Three 2.5 m rooms, zig-zag through 0.9 m doors; range, 4 beacons"
motion_model: single_integrator
observation_model: range
horizon: 36
start_mean: [0.7, 0.7]
goal: [6.7, 1.8]
goal_radius: 0.1
control_bound: 0.28
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.2, 2.2]
  - [3.8, 0.3]
  - [6.2, 2.2]
  - [6.8, 0.3]
landmark_ids: [0, 1, 2, 3]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [7.55, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 2.5], end: [7.55, 2.5], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 2.55], thickness: 0.1}
  - {type: wall, start: [7.5, -0.05], end: [7.5, 2.55], thickness: 0.1}
  - {type: wall, start: [2.5, -0.05], end: [2.5, 1.35], thickness: 0.1}   # door 1.35 .. 2.25
  - {type: wall, start: [2.5, 2.25], end: [2.5, 2.55], thickness: 0.1}
  - {type: wall, start: [5.0, -0.05], end: [5.0, 0.25], thickness: 0.1}   # door 0.25 .. 1.15
  - {type: wall, start: [5.0, 1.15], end: [5.0, 2.55], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.7, 0.7], [2.0, 1.8], [3.0, 1.8], [4.5, 0.7], [5.5, 0.7], [6.7, 1.8]]
  steps_per_segment: [9, 5, 9, 5, 8]
