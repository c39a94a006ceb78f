# What a robot tells its clients about itself: its readiness and the true system a plan
# must match. Published by sim_robot on "robot_info" latched (reliable, transient local,
# depth 1) once it serves reset_robot and steps on cmd, and again after every
# reconfiguration (revision + 1). The tracker waits for ready == true before the first
# step of an execution and rejects execute goals whose models do not match.

# Time of publication; frame of the map (REP-105) the landmarks are given in.
std_msgs/Header header

# true: the robot serves reset_robot and steps on cmd.
bool ready

# Increases by one with every publication of this node (0 for the first).
uint32 revision

# Stepping mode: "lockstep" (one step per command) or "timed" (rate_hz).
string mode

# Motion model of the true system: "single_integrator" or "unicycle".
string motion_model

# Duration dt of one step of the unicycle [s] (the problem parameter time_step); 0 for the
# single integrator.
float64 time_step

# Dimension n of the state x and m of the control u.
uint32 state_dim
uint32 control_dim

# Observation model: "range", "range_squared", "bearing" or "range_bearing".
string observation_model

# The landmarks measured (ids as in RangeMeasurement.landmark_ids, positions [m], and the
# covariance of each true position around it: all zeros = known exactly).
Landmark[] landmarks

# reset_robot refuses a state with |x| or |y| above this bound [m] (the workspace).
float64 workspace_bound

# The robot refuses a command with ||u||_2 above this bound (the actuator limit r_u; a
# relative tolerance of 1e-6): a plan must not assume a larger one.
float64 control_bound

# The true system's noises and prior, as the problem parameters of the same names
# (docs/ARCHITECTURE.md, "Parameters"): the tracker rejects an execute goal whose plan
# assumes others (beyond a relative tolerance of 1e-6). Matrices are n x n, row-major.
float64 measurement_noise
float64 distance_noise_coeff
# Variance of the bearing rows of "range_bearing" [rad^2] (the problem parameter
# bearing_noise; 0 for the other models).
float64 bearing_noise
float64[] process_noise
float64[] start_mean
float64[] initial_covariance

# Timed mode (added by issue 17; lockstep clients may ignore these). rate_hz: integration
# rate [Hz]; control_rate: the plan's step rate the robot converts cmd_vel with [Hz] (the
# single integrator's u = (linear.x, linear.y) / control_rate; the unicycle's step is its
# dt); cmd_timeout: the held cmd_vel is zeroed after this long without one [s]; the
# sampling rates [Hz] of odom (and TF odom -> base_link), of the range / range_squared
# values and of the bearing values; odom_twist_noise: the standard deviations of the
# odometry's twist (v and omega, or the two velocity components), empty when the noise is
# off.
float64 rate_hz
float64 control_rate
float64 cmd_timeout
float64 odom_rate
float64 range_rate
float64 bearing_rate
float64[] odom_twist_noise

# The frames the robot publishes (frame_prefix included): its odometry frame (parent of
# base_frame_id on /tf) and its body frame (the measurements' frame). header.frame_id is
# the map frame of the ground truth and the landmarks.
string odom_frame_id
string base_frame_id

# true: the robot publishes /clock (simulated time) and stamps everything with it.
bool publish_clock
