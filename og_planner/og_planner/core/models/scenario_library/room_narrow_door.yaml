# A room left through a 0.7 m door: 0.2 m clearance on each side of the 15 cm robot at the
# door's centre (issue 18 scenario library, hand-designed).
#
# Tests: a tight chance constraint. With kappa = Phi^-1(1 - 0.05 / 5) = 2.33 the planned
# position spread across the door must stay below 0.2 / 2.33 = 8.6 cm: the initial spread is
# 5 cm and two beacons flank the door, so the plan must keep the estimate good where it
# matters (the planner may trade information elsewhere for it).
name: room_narrow_door
description: "One 3 m room, 0.7 m door (0.2 m clearance), beacons at the door"
motion_model: single_integrator
observation_model: range
horizon: 24
start_mean: [1.0, 2.2]
goal: [4.6, 1.8]
goal_radius: 0.1
control_bound: 0.25
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [3.5, 0.4]
  - [3.5, 2.6]
  - [1.0, 1.0]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.0025, 0.0], [0.0, 0.0025]]
process_noise: [[1.0e-4, 0.0], [0.0, 1.0e-4]]
measurement_noise: 0.005
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [3.05, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 3.0], end: [3.05, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}
  - {type: wall, start: [3.0, -0.05], end: [3.0, 0.85], thickness: 0.1}   # door 0.85 .. 1.55
  - {type: wall, start: [3.0, 1.55], end: [3.0, 3.05], thickness: 0.1}
initial_waypoints:
  waypoints: [[1.0, 2.2], [2.4, 1.2], [3.6, 1.2], [4.6, 1.8]]
  steps_per_segment: [10, 7, 7]
