# Four beacons around a 4 m path with strongly distance-dependent range noise
# (R = 0.005 + 0.02 r^2) (issue 18 scenario library, hand-designed).
#
# Tests: the pull of near beacons: the straight path is 1-2 m from every beacon, a plan
# that detours toward them gains much; the bound (0.35 m per step, 1.75 x the straight
# path's) allows a detour.
name: beacon_field_distance_noise
description: "4 beacons, range noise 0.005 + 0.02 r^2, room to detour"
motion_model: single_integrator
observation_model: range
horizon: 20
start_mean: [0.0, 0.0]
goal: [4.0, 0.0]
goal_radius: 0.1
control_bound: 0.35
control_weight: [[0.01, 0.0], [0.0, 0.01]]
landmarks:
  - [0.5, 2.0]
  - [2.0, 2.5]
  - [3.5, 2.0]
  - [2.0, -1.5]
landmark_ids: [0, 1, 2, 3]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[2.0e-4, 0.0], [0.0, 2.0e-4]]
measurement_noise: 0.005
distance_coeff: 0.02
initial_waypoints:
  waypoints: [[0.0, 0.0], [4.0, 0.0]]
  steps_per_segment: [20]
