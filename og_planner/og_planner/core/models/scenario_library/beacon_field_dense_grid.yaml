# A 3 x 3 grid of range beacons, 1.2 m apart, crossed diagonally between its diagonals (issue 18 scenario
# library, hand-designed).
#
# Tests: a dense field (L = 9 rows per step): information everywhere, the plan close to the
# straight line; the cost of many rows per step (K L = 180).
name: beacon_field_dense_grid
description: "3 x 3 grid of range beacons (1.2 m), diagonal path"
motion_model: single_integrator
observation_model: range
horizon: 20
start_mean: [-0.4, -1.0]
goal: [3.0, 2.4]
goal_radius: 0.1
control_bound: 0.33
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, 0.0]
  - [1.2, 0.0]
  - [2.4, 0.0]
  - [0.0, 1.2]
  - [1.2, 1.2]
  - [2.4, 1.2]
  - [0.0, 2.4]
  - [1.2, 2.4]
  - [2.4, 2.4]
landmark_ids: [0, 1, 2, 3, 4, 5, 6, 7, 8]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.02
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-0.4, -1.0], [3.0, 2.4]]
  steps_per_segment: [20]
