# Paper Section V-A (Rafieisakhaei, Chakravorty, Kumar, CDC 2017), range-squared
# observations: the planner's default problem and the simulated robot's true system.
# Start every node with `--ros-args --params-file <this file>`.
# The values equal og_planner.core.models.scenarios.load_scenario("paper_range_squared")
# (og_planner/test/test_planner_node.py checks it). Matrices are flat, row-major.
# Doubles are written with a decimal point (ROS parameters are statically typed).
# Node sections are keyed `/**/<node>`: they match the node in any namespace (e.g.
# `ros2 launch og_planner demo.launch.py namespace:=demo`, or `-r __ns:=/demo`); a bare
# `planner:` would only match the node /planner.
/**:
  ros__parameters:
    motion_model: single_integrator     # x_{t+1} = x_t + u_t + w_t
    time_step: 0.0                      # the unicycle's dt [s]; none for the single integrator
    observation_model: range_squared    # h_i(x) = 0.5 ||x - l_i||^2
    start_mean: [-1.5, -0.5]            # x̂0
    initial_covariance: [0.025, 0.002,  # Σx0
                         0.002, 0.025]
    process_noise: [0.3, 0.0,           # Σω
                    0.0, 0.1]
    measurement_noise: 0.1              # σν (variance of each landmark's measurement)
    distance_noise_coeff: 0.0           # variance σν + c r², c = 0: the paper's model
    bearing_noise: 0.0                  # bearing rows of range_bearing only
    landmark_ids: [0, 1, 2]
    landmark_positions: [0.2, 0.0,      # landmark 0
                         0.5, 0.3,      # landmark 1
                         2.0, 1.0]      # landmark 2
    # landmark_covariances (4 per landmark) is not set: the default [] (known exactly).
    control_bound: 0.8                  # r_u (the robot's actuator limit too)
    # Obstacles (docs/ARCHITECTURE.md, "Parameters"), for the planner and the robot alike:
    # obstacle_discs (x, y, radius triples), obstacle_walls (x0, y0, x1, y1, thickness
    # quintuples), obstacle_polygon_sizes with obstacle_polygon_vertices (flat x, y) are
    # not set: the default [] (no obstacles). E.g. a wall and a pillar:
    #   obstacle_walls: [0.0, -1.0, 0.0, 1.0, 0.9]   (wider than a step of r_u = 0.8 can jump)
    #   obstacle_discs: [1.0, 1.5, 0.45]
    robot_radius: 0.0                   # r [m], the robot a disc (0: a point)
    collision_probability: 0.05         # δ: per-step collision bound (unused without obstacles)
    # Planner-only problem parameters (the robot does not declare them).
    goal: [-1.0, 2.25]                  # x_g
    goal_radius: 0.1                    # r_g
    horizon: 7                          # K
    control_weight: [0.0, 0.0,          # W^u = 0
                     0.0, 0.0]
    # Initial path: the polyline (-1.5,-0.5), (-1.4,0.21), (-1.1,1.369), (-1,2.25)
    # walked in 2, 3, 2 equal steps per segment, as K x 2 controls u_0..u_6.
    initial_path: [0.05, 0.355,
                   0.05, 0.355,
                   0.1, 0.386333333333333,
                   0.1, 0.386333333333333,
                   0.1, 0.386333333333333,
                   0.05, 0.4405,
                   0.05, 0.4405]

/**/planner:
  ros__parameters:
    default_objective: tlqg             # tlqg, og, sfim, lin_aware or initial
    default_og_measure: condition_number
    lin_aware_quadrature: gh            # lin_aware's quadrature: gh (Gauss-Hermite) or ut
    max_iterations: 200
    time_limit: 0.0                     # [s], 0 = no limit
    frame_id: map
    # Solver workers and caps (docs/ARCHITECTURE.md, "Bounded requests"); the defaults
    # fit an 8 GB machine.
    solver_workers: 2                   # worker processes (read-only)
    max_queued_requests: 4              # beyond: solver_status "busy" (read-only)
    worker_memory_limit: 3221225472     # RLIMIT_AS of each worker [bytes], 3 GiB (read-only)
    max_horizon: 10000
    max_landmarks: 200
    max_initial_guess: 20000            # values (K x m)
    max_request_bytes: 2147483648       # estimated memory of one solve [bytes], 2 GiB

# The experiment's settings of the other two nodes (their full parameter lists and
# defaults: og_planner/config/tracker.yaml and sim_robot/config/sim_robot.yaml).
/**/tracker:
  ros__parameters:
    lqr_state_weight: [1.0]             # W_x = I
    lqr_control_weight: [0.1]           # W_u = 0.1 I
    measurement_timeout: 2.0            # [s]
    reset_robot_on_execute: true        # og-demo turns this off and resets with seeds itself
    filter: auto                        # the filter each plan names (slr for lin_aware)

/**/sim_robot:
  ros__parameters:
    seed: 0
    mode: lockstep                      # one step per command: deterministic
    simulate_noise: true
