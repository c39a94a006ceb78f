# A point landmark (information source, beacon) of the robot's sensor, in the map frame.

# Identifier used in RangeMeasurement.landmark_ids; unique within one problem.
uint32 id

# Position of the landmark [m] (z is ignored by the planar models): the mapped position.
geometry_msgs/Point position

# Covariance of the landmark's true position around `position` (2 x 2, row-major, [m^2],
# symmetric PSD, |.| <= 1e6); all zeros (the default): known exactly. Folded into the measurement noise
# (R_i += H_i Sigma_l H_i^T); a beacon measured by range and bearing needs an isotropic
# covariance (s I).
float64[4] covariance
