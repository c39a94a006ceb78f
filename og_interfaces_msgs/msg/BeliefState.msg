# A Gaussian belief of the robot state: N(mean, covariance).

# Time of the belief and its frame (the "map" frame, REP-105).
std_msgs/Header header

# Time step t along the plan (0 = initial belief).
uint32 step

# State mean (length n).
float64[] mean

# State covariance (n x n, row-major, symmetric PSD).
float64[] covariance
