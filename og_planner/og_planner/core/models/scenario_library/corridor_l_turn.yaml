# An L-shaped corridor (4 m east, then 3 m north), 1.2 m free width (issue 18 scenario
# library, hand-designed).
#
# Tests: a corner. A planner that ignores walls cuts the inner corner; the chance
# constraint keeps the planned belief off it. Walls are joined at the outer corner (each
# extended by half its thickness).
name: corridor_l_turn
description: "L-shaped corridor 4 m + 3 m (1.2 m wide); range, 3 beacons"
motion_model: single_integrator
observation_model: range
horizon: 30
start_mean: [0.3, 0.0]
goal: [4.0, 2.7]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [2.0, 1.5]
  - [5.5, 1.0]
  - [4.0, 3.5]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [0.0, -0.65], end: [4.7, -0.65], thickness: 0.1}   # outer
  - {type: wall, start: [4.65, -0.7], end: [4.65, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, 0.65], end: [3.4, 0.65], thickness: 0.1}     # inner
  - {type: wall, start: [3.35, 0.6], end: [3.35, 3.0], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.3, 0.0], [4.0, 0.0], [4.0, 2.7]]
  steps_per_segment: [17, 13]
