# One range beacon beside a 3 m path (issue 18 scenario library, hand-designed).
#
# Tests: the least observable field: one range informs one direction at a time, the
# rest comes from moving around the beacon; the bound (0.3 m per step, twice the straight
# path's) leaves room to do so.
name: beacon_field_single_beacon
description: "A single range beacon 1 m beside a 3 m path"
motion_model: single_integrator
observation_model: range
horizon: 20
start_mean: [0.0, 0.0]
goal: [3.0, 0.0]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.5, 1.0]
landmark_ids: [0]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[0.0, 0.0], [3.0, 0.0]]
  steps_per_segment: [20]
