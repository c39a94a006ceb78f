# A U-shaped corridor (4 m east, 2.6 m north, 4 m west), 1.2 m free width, beacons on its
# axis of symmetry y = 1.3 (issue 18 scenario library, hand-designed).
#
# Tests: the mirror-image ambiguity in a corridor: the three beacons lie on a line, the
# outbound and return legs are each other's mirror image across it, and range-only
# measurements cannot tell them apart (the EKF linearizes around the right one; a
# particle-like spread would not). Also two inner corners.
name: corridor_u_turn
description: "U-shaped corridor (1.2 m wide), 3 collinear beacons on the symmetry axis"
motion_model: single_integrator
observation_model: range
horizon: 40
start_mean: [0.3, 0.0]
goal: [0.3, 2.6]
goal_radius: 0.1
control_bound: 0.35
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [-0.5, 1.3]
  - [2.0, 1.3]
  - [5.5, 1.3]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [0.0, -0.65], end: [4.7, -0.65], thickness: 0.1}   # outer
  - {type: wall, start: [4.65, -0.7], end: [4.65, 3.3], thickness: 0.1}
  - {type: wall, start: [4.7, 3.25], end: [0.0, 3.25], thickness: 0.1}
  - {type: wall, start: [0.0, 0.65], end: [3.4, 0.65], thickness: 0.1}     # inner
  - {type: wall, start: [3.35, 0.6], end: [3.35, 2.0], thickness: 0.1}
  - {type: wall, start: [3.4, 1.95], end: [0.0, 1.95], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.3, 0.0], [4.0, 0.0], [4.0, 2.6], [0.3, 2.6]]
  steps_per_segment: [15, 10, 15]
