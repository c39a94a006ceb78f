# Two 3 m rooms side by side: through the inner door (top) and out of the outer one
# (bottom) to a goal outside (issue 18 scenario library, hand-designed).
#
# Tests: a path that must bend twice through 1 m doors at different heights (a planner
# that ignores walls goes straight through them), with one beacon per room and one outside.
name: room_two_rooms
description: "Two 3 m rooms, doors at different heights, goal outside; range, 4 beacons"
motion_model: single_integrator
observation_model: range
horizon: 36
start_mean: [0.8, 0.8]
goal: [7.0, 1.8]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.5, 2.7]
  - [4.5, 0.3]
  - [5.5, 2.7]
  - [7.5, 0.5]
landmark_ids: [0, 1, 2, 3]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [6.05, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 3.0], end: [6.05, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}
  - {type: wall, start: [3.0, -0.05], end: [3.0, 1.7], thickness: 0.1}    # inner door 1.7 .. 2.7
  - {type: wall, start: [3.0, 2.7], end: [3.0, 3.05], thickness: 0.1}
  - {type: wall, start: [6.0, -0.05], end: [6.0, 0.4], thickness: 0.1}    # outer door 0.4 .. 1.4
  - {type: wall, start: [6.0, 1.4], end: [6.0, 3.05], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.8, 0.8], [2.5, 2.2], [3.5, 2.2], [5.5, 0.9], [6.5, 0.9], [7.0, 1.8]]
  steps_per_segment: [10, 5, 11, 5, 5]
