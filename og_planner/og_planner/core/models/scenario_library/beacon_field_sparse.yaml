# Two beacons 8.5 m apart across an 8 m field, range noise growing with the distance
# (R = 0.01 + 0.002 r^2) (issue 18 scenario library, hand-designed).
#
# Tests: a sparse field: most of the way both beacons are far and weak, so where the
# path passes them decides the final spread.
name: beacon_field_sparse
description: "2 beacons across an 8 m field, distance-dependent noise; range"
motion_model: single_integrator
observation_model: range
horizon: 40
start_mean: [0.5, 0.5]
goal: [7.5, 7.0]
goal_radius: 0.1
control_bound: 0.33
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.0, 6.0]
  - [7.0, 1.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.002
initial_waypoints:
  waypoints: [[0.5, 0.5], [7.5, 7.0]]
  steps_per_segment: [40]
