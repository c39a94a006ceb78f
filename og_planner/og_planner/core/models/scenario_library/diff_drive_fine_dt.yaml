# The unicycle at the fine time step dt = 0.05 s (20 Hz) on a short 1.3 m trip past a
# pillar, starting at right angles to the goal (issue 18 scenario library, hand-designed).
#
# Tests: the smallest time step of the library (the execution's control rate is 1 / dt)
# with a fast turn (3 rad/s) first.
name: diff_drive_fine_dt
description: "Unicycle (dt 0.05 s), 1.3 m past a pillar; range, 3 beacons"
observation_model: range
goal: [1.2, 0.4]
goal_radius: 0.15
landmarks:
  - [0.0, 1.0]
  - [1.5, 1.2]
  - [1.0, -0.8]
landmark_ids: [0, 1, 2]
measurement_noise: 0.01
robot_radius: 0.2
collision_probability: 0.05
obstacles:
  - {type: disc, center: [0.9, -0.35], radius: 0.15}
motion_model: unicycle
motion_params: {dt: 0.05}
horizon: 35
start_mean: [0, 0, 1.5707963268]
control_bound: 4.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
initial_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
distance_coeff: 0.0
# Turn-drive initial path (scenario_library.turn_drive_controls): from [0, 0, 1.5707963268]
# through [1.2, 0.4]; speed 1.0 m/s, turn rate 3.0 rad/s
# (r_u = max(speed, turn rate) / 0.75).
initial_controls:
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0, -2.77565727200746]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
  - [0.97300851082104, 0]
