# A 10 m straight drive in K = 500 small steps past one beacon 2 m off the path (issue 18
# scenario library, hand-designed).
#
# Tests: the longest horizon of the library (K = 500, 1000 decision variables) with a
# single range beacon; process noise 1e-5 per step (a fine time step).
name: long_horizon_far_500
description: "10 m straight drive, K 500, one range beacon 2 m off the path"
motion_model: single_integrator
observation_model: range
horizon: 500
start_mean: [0.0, 0.0]
goal: [10.0, 0.0]
goal_radius: 0.1
control_bound: 0.03
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [5.0, 2.0]
landmark_ids: [0]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[1.0e-5, 0.0], [0.0, 1.0e-5]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[0.0, 0.0], [10.0, 0.0]]
  steps_per_segment: [500]
