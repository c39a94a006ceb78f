# A Gaussian belief of the robot state: N(mean, covariance).

# Time of the belief and its frame (the "map" frame, REP-105).
std_msgs/Header header

# Time step t along the plan (0 = initial belief).
uint32 step

# State mean (length n).
float64[] mean

# State covariance (n x n, row-major, symmetric PSD) of the n estimated
# components only. (The tracker's `estimate`, a geometry_msgs/PoseWithCovarianceStamped,
# gives the pose axes the model does not estimate - z, roll, pitch, and yaw for the
# single integrator - the variance 1e6 (unknown, the robot_localization convention;
# og_planner.conversions.UNESTIMATED_VARIANCE), not 0, which would claim certainty.)
float64[] covariance
