# Three beacons on a line and a fourth 3 m off it; the path runs 1 m on the other side
# (issue 18 scenario library, hand-designed).
#
# Tests: one beacon off the line breaks the mirror ambiguity; its range is less precise
# (R = 0.01 + 0.002 r^2), so whether the plan approaches it is a trade-off.
name: beacon_line_broken_symmetry
description: "3 collinear beacons + 1 off the line, distance-dependent noise; range"
motion_model: single_integrator
observation_model: range
horizon: 20
start_mean: [-0.5, -1.0]
goal: [3.5, -1.0]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, 0.0]
  - [1.5, 0.0]
  - [3.0, 0.0]
  - [1.5, 3.0]
landmark_ids: [0, 1, 2, 3]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.002
initial_waypoints:
  waypoints: [[-0.5, -1.0], [3.5, -1.0]]
  steps_per_segment: [20]
