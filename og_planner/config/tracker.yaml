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
    mahalanobis_gate: true          # reject measurements with NIS > chi2.ppf(gate_probability, dim)
    gate_probability: 0.999         # threshold 16.27 for 3 landmarks (docs/ARCHITECTURE.md)
    gate_wait: 0.1                  # [s] wait for a measurement passing the gate after a gated one
    max_range: 100.0                # [m] larger ranges (range² > 0.5 max_range²) are impossible
    # The verdict (docs/ARCHITECTURE.md): abort = the goal is aborted; fail = it succeeds
    # with success = false; both with result.verdict_reasons.
    on_inconsistent: abort
    max_gated_fraction: 0.5         # more gated steps than this fraction fail the execution
    max_inconsistent_fraction: 0.1  # more NIS windows outside their band than this fail it
    consistency_window: 10          # updates per NIS window
    consistency_probability: 0.99   # band probability of a window
    nis_band: upper                 # upper: only NIS sums above the band; both: two-sided
    goal_confidence: 0.99           # the final estimate must be in the goal ball with this
    # Replanning from the live belief through the planner's plan service.
    replan_mode: "none"             # none, every (replan_period steps) or deviation
    replan_period: 10
    replan_nis_window: 5            # deviation: NIS sum of this many updates outside its band
    replan_nis_probability: 0.99
    replan_sigma_bound: 3.0         # deviation: or the estimate beyond 3 sigma of the plan
    replan_timeout: 5.0             # [s] for the planner's answer
    replan_on_failure: continue     # continue on the old plan, or abort
    replan_accept: better           # follow a replan only when predicted better (or always)
    replan_max_iterations: 0        # 0 = the planner's default
    replan_time_limit: 0.0          # [s], 0 = the planner's default
    reset_robot_on_execute: true    # reset_robot (state empty, seed -1) before each execution
    frame_id: map
    diagnostics_period: 1.0         # [s]
    # Measurement update (built by the core's BeliefEKF): auto = the filter the plan's
    # trajectory names (BeliefTrajectory.filter: slr for a lin_aware plan; ekf when it names
    # none), or ekf, iekf (iterated EKF, Gauss-Newton) or slr (statistically linearized).
    filter: auto
    iekf_max_iterations: 20         # iteration cap of iekf (an integer in [1, 1000])
    iekf_tolerance: 1.0e-10         # stop when ||x_{i+1} - x_i|| <= this (in [1e-15, 1e6])
    # [s] of computation per step (control, filter update, replan trigger; not the waits):
    # a step beyond it aborts the execution instead of blocking the tracker.
    step_time_budget: 5.0
