# A differential-drive robot measuring range and bearing of three mapped beacons whose
# positions are known to 5 cm (issue 17; not from the paper).
#
# Same robot and geometry as diff_drive_range (unicycle, dt = 0.05 s, K = 100 = 5 s at
# 20 Hz). Each beacon gives a range (sigma 10 cm) and a bearing relative to the heading
# (sigma 0.055 rad = 3.1 deg), rows 0..2 the ranges, 3..5 the bearings. The beacons'
# true positions are N(mapped, 0.0025 I) (isotropic, as a beacon measured both ways must
# be): folded into R as H Sigma_l H^T, in planning and filtering alike.
name: diff_drive_range_bearing
description: "Diff-drive (unicycle, dt 0.05 s, K 100), range + bearing of 3 uncertain beacons"
motion_model: unicycle
motion_params: {dt: 0.05}
observation_model: range_bearing
horizon: 100
start_mean: [0.0, 0.0, 0.0]
goal: [2.0, 1.0]
goal_radius: 0.15
control_bound: 1.0
control_weight: [[0.01, 0.0], [0.0, 0.001]]
landmarks:
  - [1.0, -0.8]
  - [2.6, 0.4]
  - [0.4, 1.6]
landmark_ids: [0, 1, 2]
landmark_covariances:
  - [[0.0025, 0.0], [0.0, 0.0025]]
  - [[0.0025, 0.0], [0.0, 0.0025]]
  - [[0.0025, 0.0], [0.0, 0.0025]]
initial_covariance: [[0.04, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.01]]
process_noise: [[2.0e-4, 0.0, 0.0], [0.0, 2.0e-4, 0.0], [0.0, 0.0, 1.0e-4]]
measurement_noise: 0.01
bearing_noise: 0.003
distance_coeff: 0.0
