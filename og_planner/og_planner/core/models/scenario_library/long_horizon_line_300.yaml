# Out along a line of three beacons, across it beyond the last one and back on the other
# side, K = 300 (issue 18 scenario library, hand-designed).
#
# Tests: the mirror-image ambiguity over a long horizon: the return leg is the mirror
# image of the outbound one across the beacons' line; range-only information across the
# line is weak on both legs.
name: long_horizon_line_300
description: "Out and back on both sides of 2 collinear beacons, K 300; range"
motion_model: single_integrator
observation_model: range
horizon: 300
start_mean: [-1.0, 1.5]
goal: [-1.0, -1.5]
goal_radius: 0.1
control_bound: 0.085
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, 0.0]
  - [5.0, 0.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[3.0e-5, 0.0], [0.0, 3.0e-5]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-1.0, 1.5], [7.0, 1.5], [7.0, -1.5], [-1.0, -1.5]]
  steps_per_segment: [126, 48, 126]
