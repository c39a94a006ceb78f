# Two beacons measured in range and absolute bearing by the single integrator, and one
# pillar on the straight line (issue 18 scenario library, hand-designed).
#
# Tests: range + bearing rows (no heading: absolute bearings) with a disc obstacle the
# initial path goes around.
name: beacon_field_range_bearing
description: "Range + bearing of 2 beacons, one pillar on the way"
motion_model: single_integrator
observation_model: range_bearing
horizon: 20
start_mean: [0.0, 0.0]
goal: [4.0, 0.5]
goal_radius: 0.1
control_bound: 0.32
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.0, 1.5]
  - [3.0, -1.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
bearing_noise: 0.003
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: disc, center: [2.0, 0.25], radius: 0.3}
initial_waypoints:
  waypoints: [[0.0, 0.0], [2.0, -0.5], [4.0, 0.5]]
  steps_per_segment: [10, 10]
