# Three beacons on the y axis; the path crosses their line (issue 18 scenario library,
# hand-designed).
#
# Tests: crossing the mirror line: at x = 0 every range row of H is (0, +-1), the x
# direction is unobservable, and the EKF's linearization is at its worst; where the plan
# crosses (and how fast) matters.
name: beacon_line_crossing
description: "3 collinear range beacons, path crossing their line"
motion_model: single_integrator
observation_model: range
horizon: 24
start_mean: [-2.0, -0.6]
goal: [2.0, 1.4]
goal_radius: 0.1
control_bound: 0.26
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.0, -1.5]
  - [0.0, 0.0]
  - [0.0, 1.5]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-2.0, -0.6], [2.0, 1.4]]
  steps_per_segment: [24]
