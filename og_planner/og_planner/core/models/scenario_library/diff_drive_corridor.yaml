# The unicycle (dt 0.2 s) in an L-shaped corridor 1.4 m wide, measuring range and
# heading-relative bearing of three beacons (issue 18 scenario library, hand-designed).
#
# Tests: range + bearing for the unicycle (the bearing rows inform the heading) and a
# corner taken by turning on the spot.
name: diff_drive_corridor
description: "Unicycle (dt 0.2 s) in an L corridor (1.4 m); range + bearing, 3 beacons"
observation_model: range_bearing
goal: [4.0, 2.7]
goal_radius: 0.15
landmarks:
  - [2.0, 1.5]
  - [5.5, 1.0]
  - [4.0, 3.5]
landmark_ids: [0, 1, 2]
measurement_noise: 0.01
bearing_noise: 0.003
robot_radius: 0.2
collision_probability: 0.05
obstacles:
  - {type: wall, start: [0.0, -0.75], end: [4.8, -0.75], thickness: 0.1}   # outer
  - {type: wall, start: [4.75, -0.8], end: [4.75, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, 0.75], end: [3.3, 0.75], thickness: 0.1}     # inner
  - {type: wall, start: [3.25, 0.7], end: [3.25, 3.0], thickness: 0.1}
motion_model: unicycle
motion_params: {dt: 0.2}
horizon: 39
start_mean: [0.3, 0, 0]
control_bound: 2.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
initial_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
distance_coeff: 0.0
# Turn-drive initial path (scenario_library.turn_drive_controls): from [0.3, 0, 0]
# through [4, 0], [4, 2.7]; speed 1.0 m/s, turn rate 1.5 rad/s
# (r_u = max(speed, turn rate) / 0.75).
initial_controls:
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0.973684210526316, 0]
  - [0, 1.30899693899575]
  - [0, 1.30899693899575]
  - [0, 1.30899693899575]
  - [0, 1.30899693899575]
  - [0, 1.30899693899575]
  - [0, 1.30899693899575]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
  - [0.964285714285714, 0]
