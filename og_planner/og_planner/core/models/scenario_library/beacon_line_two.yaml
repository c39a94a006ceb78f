# Two beacons, a path parallel to their line at 1 m (issue 18 scenario library,
# hand-designed; the paper's Sec. V-B has two range beacons too).
#
# Tests: the mirror-image ambiguity: two ranges are the same at a point and at its mirror
# image across the beacons' line, so the information across the line vanishes on it and is
# weak near it; the planner should keep away from the line.
name: beacon_line_two
description: "2 range beacons on a line, path parallel at 1 m"
motion_model: single_integrator
observation_model: range
horizon: 20
start_mean: [-1.0, 1.0]
goal: [3.0, 1.0]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, 0.0]
  - [2.0, 0.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-1.0, 1.0], [3.0, 1.0]]
  steps_per_segment: [20]
