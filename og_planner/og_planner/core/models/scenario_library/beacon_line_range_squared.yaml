# Three beacons on the diagonal y = x measured in squared range; the path crosses the line
# 0.5 m from the middle beacon (issue 18 scenario library, hand-designed).
#
# Tests: the mirror ambiguity under the range-squared model (paper Sec. V-A's, noise
# 0.1 m^2), whose Jacobian 2 (x - l)^T vanishes at a beacon.
name: beacon_line_range_squared
description: "3 collinear beacons (diagonal), range-squared, path crossing the line"
motion_model: single_integrator
observation_model: range_squared
horizon: 20
start_mean: [3.0, 0.0]
goal: [0.0, 2.5]
goal_radius: 0.1
control_bound: 0.27
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, 0.0]
  - [1.0, 1.0]
  - [2.0, 2.0]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.1
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[3.0, 0.0], [0.0, 2.5]]
  steps_per_segment: [20]
