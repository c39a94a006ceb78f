# A 2.5 m room left through a 1 m door in its top wall, measured in range and (absolute)
# bearing of two beacons (issue 18 scenario library, hand-designed).
#
# Tests: range + bearing for the single integrator (no heading: bearings are absolute,
# rows 0..1 ranges, 2..3 bearings; sigma 10 cm and 0.055 rad) and a horizontal door.
name: room_range_bearing
description: "One 2.5 m room, door in the top wall; range + bearing of 2 beacons"
motion_model: single_integrator
observation_model: range_bearing
horizon: 20
start_mean: [0.6, 0.6]
goal: [1.8, 3.6]
goal_radius: 0.1
control_bound: 0.24
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [2.2, 0.4]
  - [0.3, 3.3]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
bearing_noise: 0.003
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [2.55, 0.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 2.55], thickness: 0.1}
  - {type: wall, start: [2.5, -0.05], end: [2.5, 2.55], thickness: 0.1}
  - {type: wall, start: [-0.05, 2.5], end: [0.75, 2.5], thickness: 0.1}   # door 0.75 .. 1.75
  - {type: wall, start: [1.75, 2.5], end: [2.55, 2.5], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.6, 0.6], [1.25, 2.0], [1.25, 3.0], [1.8, 3.6]]
  steps_per_segment: [9, 6, 5]
