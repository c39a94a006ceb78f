# The unicycle (dt 0.2 s) facing a wall with the goal behind it: it must turn around
# (issue 18 scenario library, hand-designed).
#
# Tests: a large heading change (169 deg) before any progress: the heading uncertainty
# turns into position uncertainty on the way back; the wall 0.8 m ahead punishes a plan
# that drives forward to turn.
name: diff_drive_u_turn
description: "Unicycle (dt 0.2 s) must turn around before a wall; range, 3 beacons"
observation_model: range
goal: [-2.5, 0.5]
goal_radius: 0.15
landmarks:
  - [-1.0, 1.5]
  - [-2.0, -1.5]
  - [0.5, -1.5]
landmark_ids: [0, 1, 2]
measurement_noise: 0.01
robot_radius: 0.2
collision_probability: 0.05
obstacles:
  - {type: wall, start: [1.0, -1.0], end: [1.0, 1.0], thickness: 0.1}
motion_model: unicycle
motion_params: {dt: 0.2}
horizon: 23
start_mean: [0, 0, 0]
control_bound: 2.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
initial_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
distance_coeff: 0.0
# Turn-drive initial path (scenario_library.turn_drive_controls): from [0, 0, 0]
# through [-2.5, 0.5]; speed 1.0 m/s, turn rate 1.5 rad/s
# (r_u = max(speed, turn rate) / 0.75).
initial_controls:
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0, 1.47209854686996]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
  - [0.98058067569092, 0]
