# An S-bend (3 m east, 2.5 m north, 3 m east), 1.0 m free width (issue 18 scenario
# library, hand-designed).
#
# Tests: a narrower corridor with a left then a right corner (0.35 m clearance beyond the
# robot on the axis) and a smaller initial spread (7 cm).
name: corridor_s_bend
description: "S-bend corridor (1.0 m wide), left then right corner; range, 3 beacons"
motion_model: single_integrator
observation_model: range
horizon: 32
start_mean: [0.3, 0.0]
goal: [5.7, 2.5]
goal_radius: 0.1
control_bound: 0.34
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.5, 1.5]
  - [4.5, 1.0]
  - [3.0, 3.8]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.005, 0.0], [0.0, 0.005]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [0.0, 0.55], end: [2.5, 0.55], thickness: 0.1}     # left side
  - {type: wall, start: [2.45, 0.5], end: [2.45, 3.1], thickness: 0.1}
  - {type: wall, start: [2.4, 3.05], end: [6.0, 3.05], thickness: 0.1}
  - {type: wall, start: [0.0, -0.55], end: [3.6, -0.55], thickness: 0.1}   # right side
  - {type: wall, start: [3.55, -0.6], end: [3.55, 2.0], thickness: 0.1}
  - {type: wall, start: [3.5, 1.95], end: [6.0, 1.95], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.3, 0.0], [3.0, 0.0], [3.0, 2.5], [5.7, 2.5]]
  steps_per_segment: [11, 10, 11]
