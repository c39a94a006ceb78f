# Paper Section V-C "Another Range-Only Scenario" (Figs. 3a/3b, 4): low noise.
# Every number below is exactly as printed in the paper.
#
# Modelling choices (not printed in the paper, documented here):
# * "z in R" with several information sources: we stack one scalar
#   measurement per landmark, z in R^L, with independent noise, so
#   Sigma_nu = sigma_nu * I_L where measurement_noise = sigma_nu is a VARIANCE.
# * Range model h_i(x) = ||x - l_i|| (paper Section III-A).
# * Initial path: the printed 3-segment polyline with K = 7 steps split 2, 3, 2
#   over the segments, proportional to the segment lengths
#   0.717 / 1.197 / 0.887 m, giving step lengths 0.36 / 0.40 / 0.44 m <= r_u = 0.8.
# * The paper's control constraint index 1 <= t <= K is read as t = 0..K-1.
name: paper_range_low_noise
description: "Paper Sec. V-C: range, landmarks (0,1) (0.5,0.5) (0.1,1.4), low noise"
motion_model: single_integrator
observation_model: range
horizon: 7
start_mean: [-1.5, -0.5]
goal: [-1.0, 2.25]
goal_radius: 0.1
control_bound: 0.8
control_weight: [[0.0, 0.0], [0.0, 0.0]]
landmarks:
  - [0.0, 1.0]
  - [0.5, 0.5]
  - [0.1, 1.4]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.02, 0.0], [0.0, 0.02]]
process_noise: [[0.1, 0.0], [0.0, 0.1]]
measurement_noise: 0.0001
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-1.5, -0.5], [-1.4, 0.21], [-1.1, 1.369], [-1.0, 2.25]]
  steps_per_segment: [2, 3, 2]
