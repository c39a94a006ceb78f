# Parameters of tracker_node (node name `tracker`). Give this file after the scenario file:
#   tracker_node --ros-args --params-file paper_range_squared.yaml --params-file tracker.yaml
# (the tracker takes its problem from each execute goal, so it needs no problem parameters).
# Doubles are written with a decimal point. `/**/tracker`: the node in any namespace.
/**/tracker:
  ros__parameters:
    # LQR weights of u_t = u^p_t - L_t (x̂_t - x^p_t): [s] = s*I, n (m) values = a diagonal,
    # n*n (m*m) values = a row-major matrix. W_x = I, W_u = 0.1 I give L_t ≈ 0.92 I for the
    # single integrator: the estimated deviation is almost removed each step, so the EKF
    # linearizes close to the plan's points; the result is clipped to ||u|| <= r_u.
    lqr_state_weight: [1.0]
    lqr_control_weight: [0.1]
    measurement_timeout: 2.0        # [s] without a valid measurement -> the action aborts
    retransmit_period: 0.02         # [s] between retransmissions of an unanswered command
    mahalanobis_gate: false         # reject measurements with NIS > chi2.ppf(gate_probability, dim)
    gate_probability: 0.99
    reset_robot_on_execute: true    # reset_robot (state empty, seed -1) before each execution
    frame_id: map
    diagnostics_period: 1.0         # [s]
    # Measurement update (built by the core's BeliefEKF): auto = the filter the plan's
    # trajectory names (BeliefTrajectory.filter: slr for a lin_aware plan; ekf when it names
    # none), or ekf, iekf (iterated EKF, Gauss-Newton) or slr (statistically linearized).
    filter: auto
    iekf_max_iterations: 20         # iteration cap of iekf (an integer >= 1)
    iekf_tolerance: 1.0e-10         # stop when ||x_{i+1} - x_i|| <= this (finite, > 0)
