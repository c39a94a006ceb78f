# A straight 6 m corridor, 1.2 m free width, with the only two beacons on its axis beyond
# the ends (issue 18 scenario library, hand-designed).
#
# Tests: lateral unobservability next to walls. Ranges to beacons on the axis carry no
# information across it while the robot drives along it, so the lateral spread only grows
# (process noise) and the walls' chance constraints bind; leaving the axis would inform
# but the walls forbid going far.
name: corridor_straight
description: "Straight 6 m corridor (1.2 m wide), 2 beacons on its axis; range"
motion_model: single_integrator
observation_model: range
horizon: 24
start_mean: [0.3, 0.0]
goal: [5.7, 0.0]
goal_radius: 0.1
control_bound: 0.3
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [-0.5, 0.0]
  - [6.5, 0.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.01
distance_coeff: 0.0
robot_radius: 0.15
collision_probability: 0.05
obstacles:
  - {type: wall, start: [0.0, 0.65], end: [6.0, 0.65], thickness: 0.1}
  - {type: wall, start: [0.0, -0.65], end: [6.0, -0.65], thickness: 0.1}
initial_waypoints:
  waypoints: [[0.3, 0.0], [5.7, 0.0]]
  steps_per_segment: [24]
