# Paper Section V-A "Range-Squared-Only Observations" (Figs. 1a/1b, 2a).
# Every number below is exactly as printed in the paper.
#
# Modelling choices (not printed in the paper, documented here):
# * "z in R" with several information sources: we stack one scalar
#   measurement per landmark, z in R^L, with independent noise, so
#   Sigma_nu = sigma_nu * I_L where measurement_noise = sigma_nu is a VARIANCE.
# * Range-squared model h_i(x) = 1/2 ||x - l_i||^2 (paper Section III-B), H_i = (x - l_i)^T.
# * Initial path: the printed 3-segment polyline with K = 7 steps split 2, 3, 2
#   over the segments, proportional to the segment lengths
#   0.717 / 1.197 / 0.887 m, giving step lengths 0.36 / 0.40 / 0.44 m <= r_u = 0.8.
# * The paper's control constraint index 1 <= t <= K is read as t = 0..K-1
#   (the decision variables are u_0..u_{K-1}).
name: paper_range_squared
description: "Paper Sec. V-A: range-squared, landmarks (0.2,0) (0.5,0.3) (2,1)"
motion_model: single_integrator     # x_{t+1} = x_t + u_t + w_t (paper eq. example system)
observation_model: range_squared
horizon: 7                          # K
start_mean: [-1.5, -0.5]            # x_hat_0
goal: [-1.0, 2.25]                  # x_g
goal_radius: 0.1                    # r_g
control_bound: 0.8                  # r_u
control_weight: [[0.0, 0.0], [0.0, 0.0]]   # W^u_t = 0 I_2
landmarks:
  - [0.2, 0.0]
  - [0.5, 0.3]
  - [2.0, 1.0]
landmark_ids: [0, 1, 2]
initial_covariance: [[0.025, 0.002], [0.002, 0.025]]   # Sigma_x0
process_noise: [[0.3, 0.0], [0.0, 0.1]]                # Sigma_omega
measurement_noise: 0.1                                 # Sigma_nu (variance, per landmark)
distance_coeff: 0.0
initial_waypoints:
  waypoints: [[-1.5, -0.5], [-1.4, 0.21], [-1.1, 1.369], [-1.0, 2.25]]
  steps_per_segment: [2, 3, 2]
