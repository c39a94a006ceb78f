# Noisy measurements of several landmarks (beacons) taken at one time
# (sensor_msgs/Range carries neither a landmark id nor a variance).

# Time of the measurement (the sample time, not the publication time), frame of the
# sensor ("base_link", with the robot's frame_prefix).
std_msgs/Header header

# Lockstep: time step t of the simulated system this measurement belongs to.
# Timed: the simulator's integration-step count at the sample (informative only; the
# tracker fuses timed measurements by header.stamp).
uint32 step

# Observation model of the robot: "range" (||p - l||), "range_squared" (0.5 ||p - l||^2),
# "bearing" [rad] or "range_bearing" (every beacon measured by range and by bearing).
# A bearing is relative to the robot's heading when the robot has one (the unicycle:
# atan2(l_y - p_y, l_x - p_x) - theta, wrapped to [-pi, pi)), else the direction of the
# robot seen from the landmark in the map frame (atan2(p_y - l_y, p_x - l_x)).
string model

# Kind of each value: "range", "range_squared" or "bearing" (same length as values);
# empty: every value is of the kind `model` names (a single-kind model).
string[] kinds

# Id of the landmark of each value (same length as values).
uint32[] landmark_ids

# Measured values, one per (landmark, kind).
float64[] values

# Variance of each value's noise (same length as values).
float64[] variances
