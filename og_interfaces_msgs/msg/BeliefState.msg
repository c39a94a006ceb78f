# A belief of the robot state: N(mean, covariance), or a Gaussian mixture whose moments
# are mean and covariance and whose components follow.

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

# A second mode of the belief carries weight: the filter's own flag after the update that
# brought the belief to `step` (og_planner.core.estimation.gaussian_sum.ambiguous_modes:
# components within Mahalanobis distance 3 form one mode; ambiguous when the second-heaviest
# mode weighs >= 0.05; the particle filter (pf): og_planner.core.estimation.particle.
# cloud_ambiguous, the same meaning for its cloud). Always false for the unimodal filters
# (ekf, iekf, slr), for the prior (step 0) and for beliefs that are not a filter's (planned
# beliefs, ground_truth_state).
bool ambiguous

# The mixture's components, heaviest first (weights sum to 1; their moments are mean and
# covariance above). Empty for one Gaussian: the unimodal filters (ekf, iekf, slr), planned
# beliefs, ground_truth_state; empty for the particle filter (pf) too (its particles are not
# published). The Gaussian-sum filter (gsf): its active components (at most its
# max_components; one of weight 1 at the prior).
#
# (Wire layout, issue 18's Obstacle lesson: after the covariance, `ambiguous` puts the
# length of `components` 4 bytes past an 8-byte boundary, so that an empty `components` ends
# on an 8-byte boundary and needs no alignment padding, whichever CDR implementation writes
# or reads it: Fast-CDR's bytes, as recorded, decode with rosbags' reader with and without
# components, alone and inside BeliefTrajectory and the Execute action.)
BeliefComponent[] components
