# Noisy measurements of several landmarks taken at one time step
# (sensor_msgs/Range carries neither a landmark id nor a variance).

# Time of the measurement, frame of the sensor ("base_link").
std_msgs/Header header

# Time step t of the simulated system this measurement belongs to.
uint32 step

# Observation model: "range" (||x - l||), "range_squared" (0.5 ||x - l||^2) or
# "bearing" [rad].
string model

# Id of the landmark of each value (same length as values).
uint32[] landmark_ids

# Measured values, one per landmark.
float64[] values

# Variance of each value's noise (same length as values).
float64[] variances
