# A 15.5 m tour around a 4 m square in K = 200 steps, two beacons outside it (issue 18
# scenario library, hand-designed).
#
# Tests: a long horizon (K = 200, the O(K) stagewise Newton step of the interior point)
# with small steps (process noise 3e-5 per step: a finer time step); the spread grows on
# the far sides of the square.
name: long_horizon_tour_200
description: "Tour of a 4 m square, K 200, 2 range beacons outside"
motion_model: single_integrator
observation_model: range
horizon: 200
start_mean: [0.0, 0.0]
goal: [0.0, 3.5]
goal_radius: 0.1
control_bound: 0.11
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [2.0, -1.5]
  - [5.5, 2.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[3.0e-5, 0.0], [0.0, 3.0e-5]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 3.5]]
  steps_per_segment: [52, 52, 52, 44]
