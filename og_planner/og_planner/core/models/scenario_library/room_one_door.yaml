# One room (3 m x 3 m, walls 10 cm thick) left through a 1 m door in its right wall; the goal
# is outside (issue 18 scenario library, hand-designed).
#
# Tests: the chance constraint at a door. The initial path runs through the door's centre
# (clearance 0.5 - 0.05 - 0.15 = 0.35 m beyond the robot's 15 cm radius, i.e. 3.5 sigma of
# the initial 10 cm spread); a planner that ignores the walls cuts the corner through the
# wall. Two beacons inside the room, one outside (walls do not occlude beacons).
name: room_one_door
description: "One 3 m room, 1 m door, goal outside; range to 3 beacons"
motion_model: single_integrator
observation_model: range
horizon: 24
start_mean: [0.8, 2.3]
goal: [4.5, 1.0]
goal_radius: 0.1
control_bound: 0.25
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [1.0, 0.5]
  - [2.0, 2.8]
  - [5.0, 2.5]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [3.05, 0.0], thickness: 0.1}   # bottom
  - {type: wall, start: [-0.05, 3.0], end: [3.05, 3.0], thickness: 0.1}   # top
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}   # left
  - {type: wall, start: [3.0, -0.05], end: [3.0, 1.0], thickness: 0.1}    # right, below the door
  - {type: wall, start: [3.0, 2.0], end: [3.0, 3.05], thickness: 0.1}     # right, above the door
# Start -> 0.5 m before the door -> 0.5 m past it -> goal, in 11 + 6 + 7 steps
# (0.17 m per step, 0.68 r_u).
initial_waypoints:
  waypoints: [[0.8, 2.3], [2.5, 1.5], [3.5, 1.5], [4.5, 1.0]]
  steps_per_segment: [11, 6, 7]
