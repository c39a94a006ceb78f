# A zig-zag of five 2.5 m legs in K = 250 steps, measured in squared range of two beacons
# (issue 18 scenario library, hand-designed).
#
# Tests: a long horizon (K = 250) under the range-squared model (whose information grows
# with the distance: the legs far from the beacons are not the worst), with small steps
# (process noise 3e-5 per step). The library keeps its long horizons obstacle-free: with
# obstacles the interior point's Newton system is dense (2K unknowns), and a K = 240
# room took about 100 s to plan.
name: long_horizon_zigzag_250
description: "Zig-zag of 5 legs, K 250; range-squared, 2 beacons"
motion_model: single_integrator
observation_model: range_squared
horizon: 250
start_mean: [0.0, 0.0]
goal: [5.0, 0.0]
goal_radius: 0.1
control_bound: 0.07
control_weight: [[0.001, 0.0], [0.0, 0.001]]
landmarks:
  - [1.0, 3.0]
  - [4.0, -1.0]
landmark_ids: [0, 1]
initial_covariance: [[0.01, 0.0], [0.0, 0.01]]
process_noise: [[3.0e-5, 0.0], [0.0, 3.0e-5]]
measurement_noise: 0.1
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[0.0, 0.0], [1.0, 2.0], [2.0, 0.0], [3.0, 2.0], [4.0, 0.0], [5.0, 0.0]]
  steps_per_segment: [56, 56, 56, 56, 26]
