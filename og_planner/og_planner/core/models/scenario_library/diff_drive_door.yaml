# A differential-drive robot (unicycle, dt 0.2 s, radius 20 cm) leaving a 3 m room through
# a 1.2 m door (issue 18 scenario library, hand-designed).
#
# Tests: the chance constraint for the unicycle (position rows of the closed-loop spread),
# heading-dependent motion through a door (0.4 m clearance beyond the robot).
name: diff_drive_door
description: "Unicycle (dt 0.2 s) through a 1.2 m door; range, 3 beacons"
observation_model: range
goal: [4.5, 2.3]
goal_radius: 0.15
landmarks:
  - [1.0, 2.5]
  - [2.5, 0.4]
  - [5.0, 1.0]
landmark_ids: [0, 1, 2]
measurement_noise: 0.01
robot_radius: 0.2
collision_probability: 0.05
obstacles:
  - {type: wall, start: [-0.05, 0.0], end: [3.05, 0.0], thickness: 0.1}
  - {type: wall, start: [-0.05, 3.0], end: [3.05, 3.0], thickness: 0.1}
  - {type: wall, start: [0.0, -0.05], end: [0.0, 3.05], thickness: 0.1}
  - {type: wall, start: [3.0, -0.05], end: [3.0, 0.9], thickness: 0.1}   # door 0.9 .. 2.1
  - {type: wall, start: [3.0, 2.1], end: [3.0, 3.05], thickness: 0.1}
motion_model: unicycle
motion_params: {dt: 0.2}
horizon: 29
start_mean: [0.8, 0.8, 0]
control_bound: 2.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
initial_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
distance_coeff: 0.0
# Turn-drive initial path (scenario_library.turn_drive_controls): from [0.8, 0.8, 0]
# through [2.4, 1.5], [3.6, 1.5], [4.5, 2.3]; speed 1.0 m/s, turn rate 1.5 rad/s
# (r_u = max(speed, turn rate) / 0.75).
initial_controls:
  - [0, 1.03102610399347]
  - [0, 1.03102610399347]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0.970236066476277, 0]
  - [0, -1.03102610399347]
  - [0, -1.03102610399347]
  - [1, 0]
  - [1, 0]
  - [1, 0]
  - [1, 0]
  - [1, 0]
  - [1, 0]
  - [0, 1.21107056780288]
  - [0, 1.21107056780288]
  - [0, 1.21107056780288]
  - [0.860113898485164, 0]
  - [0.860113898485164, 0]
  - [0.860113898485164, 0]
  - [0.860113898485164, 0]
  - [0.860113898485164, 0]
  - [0.860113898485164, 0]
  - [0.860113898485164, 0]
