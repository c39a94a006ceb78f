# A room whose beacons are all far outside (6-7 m), with range noise growing with the
# distance (R = 0.01 + 0.005 r^2) (issue 18 scenario library, hand-designed).
#
# Tests: leaving a room almost blind: the estimate degrades inside and only improves on
# the way to the beacons, so the chance constraint at the door (1.1 m) binds on a spread
# the measurements barely shrink.
name: room_far_beacons
description: "One 3 m room, beacons 6-7 m away, distance-dependent noise; range"
motion_model: single_integrator
observation_model: range
horizon: 24
start_mean: [0.6, 0.6]
goal: [4.2, 2.5]
goal_radius: 0.1
control_bound: 0.27
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [7.0, 0.0]
  - [6.5, 4.0]
  - [2.0, 7.0]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.005
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [3.05, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 3.0], end: [3.05, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}
  - {type: wall, start: [3.0, -0.05], end: [3.0, 0.95], thickness: 0.1}   # door 0.95 .. 2.05
  - {type: wall, start: [3.0, 2.05], end: [3.0, 3.05], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.6, 0.6], [2.5, 1.5], [3.5, 1.5], [4.2, 2.5]]
  steps_per_segment: [12, 5, 7]
