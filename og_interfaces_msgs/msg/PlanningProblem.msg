# A planning problem under observation uncertainty (Problems 2 and 3 of
# Rafieisakhaei, Chakravorty, Kumar, CDC 2017).
#
# The state dimension n and control dimension m follow from motion_model
# ("single_integrator": n = 2, m = 2; "unicycle": n = 3 (x, y, theta), m = 2 (v, omega)).
# Matrices are flattened row-major. In a Plan request every field is optional:
# an empty array, a zero number or an empty string means "use the planner
# node's default (its ROS parameters)".
#
# Accepted ranges (og_planner.core.problem; a value outside is refused with
# success = false and a message naming the field, before it is used):
# positions |.| <= 1e6 [m]; covariance / weight entries |.| <= 1e6; horizon
# 1..10000; at most 200 landmarks with unique ids 0..2^31-1 (int32 RViz marker
# ids); at most 500 obstacles of at most 64 corners, the start mean and the
# goal clear of them by robot_radius; all values finite.

# Mean of the initial belief, x^p_0 = E[x_0] (length n, |.| <= 1e6).
float64[] start_mean

# Initial covariance Sigma_x0 = P+_0 (n x n, row-major, symmetric PSD, |.| <= 1e6).
float64[] initial_covariance

# Goal position x_g [m] (length 2: the planar position of the final state; |.| <= 1e6).
float64[] goal

# Goal radius r_g [m], 0 < r_g <= 1e6: the plan must satisfy ||x^p_K - x_g|| <= r_g.
float64 goal_radius

# Planning horizon K >= 1, at most 10000 (number of controls; K + 1 beliefs).
uint32 horizon

# Control-norm bound r_u, 0 < r_u <= 1e6: ||u^p_t|| <= r_u for t = 0..K-1.
float64 control_bound

# Control weight W^u (m x m, row-major, PSD, |.| <= 1e6); empty means zero weight.
float64[] control_weight

# Process-noise covariance Sigma_omega (n x n, row-major, symmetric PSD, |.| <= 1e6).
float64[] process_noise

# Measurement-noise variance sigma_nu of each landmark measurement [m^2 for
# range, m^4 for range_squared, rad^2 for bearing], 1e-30 <= sigma_nu <= 1e6:
# Sigma_nu = sigma_nu * I.
float64 measurement_noise

# Distance-dependent noise: the variance of landmark i's measurement is
# sigma_nu + distance_noise_coeff * r_i^2 (r_i the distance to the landmark); 0 = off;
# at most 1e6.
float64 distance_noise_coeff

# Measurement-noise variance of the bearing rows of "range_bearing" [rad^2],
# 1e-30 <= bearing_noise <= 1e6 there; 0 = the node's default (unused by other models).
float64 bearing_noise
# Motion model name: "single_integrator" or "unicycle".
string motion_model

# Duration dt of one step of the unicycle [s] (x+ = x + v cos(theta) dt, ...), 0 < dt <= 1e6;
# 0 = the node's default (a plan's problem: the model's default, 1 s). Unused by the
# single integrator (0).
float64 time_step

# Observation model name: "range" (||x - l||), "range_squared" (0.5 ||x - l||^2),
# "bearing" or "range_bearing" (a range and a bearing of every landmark). A bearing is
# relative to the heading for the unicycle (atan2(l_y - y, l_x - x) - theta), else the
# direction of the robot seen from the landmark in the map frame (atan2(y - l_y, x - l_x)).
string observation_model

# Landmarks observed at every step: 1 to 200, unique ids 0..2^31-1, positions |.| <= 1e6.
Landmark[] landmarks

# Obstacles to keep clear of (discs and convex polygons, Obstacle.msg): at most 500; the
# start mean and the goal centre must be clear of each by robot_radius. In a Plan request
# an empty list means the node's obstacles (its obstacle_* parameters; none by default).
Obstacle[] obstacles

# Radius r of the robot, a disc [m], 0 <= r <= 1e6: it is in collision when its centre is
# closer than r to an obstacle. In a Plan request 0 means the node's robot_radius (0 by
# default: a point robot).
float64 robot_radius

# Bound delta on the probability that the robot is in collision at any one step under the
# planned belief (the chance constraint), 0 < delta < 0.5. 0 means the node's
# collision_probability (0.05 when it sets none). Unused without obstacles.
float64 collision_probability
