# The room of room_one_door measured in squared range (paper Sec. V-A's model), beacons
# moved to the corners (issue 18 scenario library, hand-designed).
#
# Tests: the range-squared model (its information grows with the distance, unlike the
# range's) with walls; noise 0.1 m^2 as in the paper's range-squared scenario.
name: room_one_door_range_squared
description: "One 3 m room, 1 m door, goal outside; range-squared to 3 corner beacons"
motion_model: single_integrator
observation_model: range_squared
horizon: 24
start_mean: [0.8, 2.3]
goal: [4.5, 1.0]
goal_radius: 0.1
control_bound: 0.25
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.5, 0.5]
  - [2.5, 2.5]
  - [4.5, 2.5]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.1
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [3.05, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 3.0], end: [3.05, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}
  - {type: wall, start: [3.0, -0.05], end: [3.0, 1.0], thickness: 0.1}
  - {type: wall, start: [3.0, 2.0], end: [3.0, 3.05], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.8, 2.3], [2.5, 1.5], [3.5, 1.5], [4.5, 1.0]]
  steps_per_segment: [11, 6, 7]
