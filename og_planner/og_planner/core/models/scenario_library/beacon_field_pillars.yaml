# A slalom between three pillars (discs, 25 cm) among four beacons (issue 18 scenario
# library, hand-designed).
#
# Tests: disc obstacles (the chance constraint along the normal to each disc); the
# pillars overlap the straight line alternately, the initial path weaves between them
# with 0.34 m clearance beyond the robot.
name: beacon_field_pillars
description: "Slalom between 3 pillars (discs), 4 range beacons"
motion_model: single_integrator
observation_model: range
horizon: 32
start_mean: [0.0, 0.0]
goal: [6.0, 0.0]
goal_radius: 0.1
control_bound: 0.31
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.5, 1.5]
  - [3.0, 1.8]
  - [5.5, -1.5]
  - [3.0, -1.8]
landmark_ids: [0, 1, 2, 3]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: disc, center: [1.5, 0.35], radius: 0.25}
  - {type: disc, center: [3.0, -0.35], radius: 0.25}
  - {type: disc, center: [4.5, 0.35], radius: 0.25}
initial_waypoints:
  waypoints: [[0.0, 0.0], [1.5, -0.6], [3.0, 0.6], [4.5, -0.6], [6.0, 0.0]]
  steps_per_segment: [7, 9, 9, 7]
