# A control input u_t to apply for one step of the discrete-time motion model.

# Time the command was issued.
std_msgs/Header header

# Time step t the command belongs to (the robot applies it to x_t).
uint32 step

# Control vector (length m): (dx, dy) for the single integrator,
# (v [m/step], omega [rad/step]) for the unicycle.
float64[] values
