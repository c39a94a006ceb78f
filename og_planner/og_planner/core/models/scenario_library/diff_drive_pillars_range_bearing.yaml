# The unicycle (dt 0.2 s) weaving between two pillars, measuring range and heading-relative
# bearing of three beacons whose positions are known to 5 cm (issue 18 scenario library,
# hand-designed; the beacon model of diff_drive_range_bearing).
#
# Tests: disc obstacles for the unicycle and uncertain beacons (their covariance folded
# into R, in planning and filtering alike).
name: diff_drive_pillars_range_bearing
description: "Unicycle (dt 0.2 s) between 2 pillars; range + bearing of 3 uncertain beacons"
observation_model: range_bearing
goal: [5.0, 0.0]
goal_radius: 0.15
landmarks:
  - [1.0, 1.5]
  - [2.5, -1.5]
  - [4.5, 1.5]
landmark_ids: [0, 1, 2]
landmark_covariances:
  - [[0.0025, 0.0], [0.0, 0.0025]]
  - [[0.0025, 0.0], [0.0, 0.0025]]
  - [[0.0025, 0.0], [0.0, 0.0025]]
measurement_noise: 0.01
bearing_noise: 0.003
robot_radius: 0.2
collision_probability: 0.05
obstacles:
  - {type: disc, center: [1.5, 0.1], radius: 0.3}
  - {type: disc, center: [3.5, -0.1], radius: 0.3}
motion_model: unicycle
motion_params: {dt: 0.2}
horizon: 45
start_mean: [0, 0, 0.3]
control_bound: 2.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
initial_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
distance_coeff: 0.0
# Turn-drive initial path (scenario_library.turn_drive_controls): from [0, 0, 0.3]
# through [1.5, -0.85], [3.5, 0.85], [5, 0]; speed 1.0 m/s, turn rate 1.5 rad/s
# (r_u = max(speed, turn rate) / 0.75).
initial_controls:
  - [0, -1.35924834576496]
  - [0, -1.35924834576496]
  - [0, -1.35924834576496]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0, 1.2200430717012]
  - [0, 1.2200430717012]
  - [0, 1.2200430717012]
  - [0, 1.2200430717012]
  - [0, 1.2200430717012]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0.937457482029049, 0]
  - [0, -1.2200430717012]
  - [0, -1.2200430717012]
  - [0, -1.2200430717012]
  - [0, -1.2200430717012]
  - [0, -1.2200430717012]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
  - [0.957829980531481, 0]
