# Three beacons on a line, a straight path 0.4 m beside it (issue 18 scenario library,
# hand-designed).
#
# Tests: the mirror-image ambiguity close to the line: the cross-line information is
# small near it, so the T-LQG plan should move away from the line and come back.
name: beacon_line_three_parallel
description: "3 collinear range beacons, path 0.4 m beside their line"
motion_model: single_integrator
observation_model: range
horizon: 20
start_mean: [-0.5, 0.4]
goal: [3.5, 0.4]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, 0.0]
  - [1.5, 0.0]
  - [3.0, 0.0]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-0.5, 0.4], [3.5, 0.4]]
  steps_per_segment: [20]
