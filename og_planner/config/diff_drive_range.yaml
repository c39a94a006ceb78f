# A differential-drive robot (unicycle x = (x, y, theta), u = (v [m/s], omega [rad/s]))
# among three range beacons (issue 17; not from the paper): the planner's default problem
# and the simulated robot's true system.
#   ros2 launch og_planner demo.launch.py params_file:=<this file> [sim_mode:=timed]
#   og-demo --scenario diff_drive_range
# The values equal og_planner.core.models.scenarios.load_scenario("diff_drive_range")
# (og_planner/test/test_diff_drive_config.py checks it). Matrices are flat, row-major.
# Doubles are written with a decimal point (ROS parameters are statically typed). Node
# sections are keyed `/**/<node>` (the node in any namespace). Not set here, so that their
# defaults apply (an empty list cannot be typed from YAML): `initial_path` (a straight line
# to the goal) and `landmark_covariances` (every beacon known exactly).
/**:
  ros__parameters:
    motion_model: unicycle              # x+ = x + v cos(theta) dt, y+ = ..., theta+ = theta + omega dt
    time_step: 0.05                     # dt [s]: 20 steps per second (the control rate)
    observation_model: range            # h_i(x) = ||p - l_i||
    start_mean: [0.0, 0.0, 0.0]         # x̂0 = (x, y, theta)
    initial_covariance: [0.04, 0.0, 0.0,  # Σx0: 20 cm, 20 cm, 5.7 deg
                         0.0, 0.04, 0.0,
                         0.0, 0.0, 0.01]
    process_noise: [2.0e-4, 0.0, 0.0,   # Σω per step: 1.4 cm, 1.4 cm, 0.57 deg
                    0.0, 2.0e-4, 0.0,
                    0.0, 0.0, 1.0e-4]
    measurement_noise: 0.01             # σν: variance of each range [m²] (10 cm)
    distance_noise_coeff: 0.0
    bearing_noise: 0.0                  # bearing rows of range_bearing only
    landmark_ids: [0, 1, 2]
    landmark_positions: [1.0, -0.8,     # beacon 0
                         2.6, 0.4,      # beacon 1
                         0.4, 1.6]      # beacon 2
    control_bound: 1.0                  # r_u: ||(v, omega)|| <= 1 (the robot's limit too)
    # Obstacles (docs/ARCHITECTURE.md, "Parameters"), for the planner and the robot alike:
    # obstacle_discs (x, y, radius triples), obstacle_walls (x0, y0, x1, y1, thickness
    # quintuples), obstacle_polygon_sizes with obstacle_polygon_vertices (flat x, y) are
    # not set: the default [] (no obstacles). E.g. a wall and a pillar:
    #   obstacle_walls: [0.0, -1.0, 0.0, 1.0, 0.1]
    #   obstacle_discs: [1.0, 1.5, 0.2]
    robot_radius: 0.0                   # r [m], the robot a disc (0: a point)
    collision_probability: 0.05         # δ: per-step collision bound (unused without obstacles)
    # Planner-only problem parameters (the robot does not declare them).
    goal: [2.0, 1.0]                    # x_g
    goal_radius: 0.15                   # r_g
    horizon: 100                        # K: 5 s at 20 Hz
    control_weight: [0.01, 0.0,         # W^u
                     0.0, 0.001]

/**/planner:
  ros__parameters:
    default_objective: tlqg             # tlqg, og, sfim, lin_aware or initial
    default_og_measure: condition_number
    lin_aware_quadrature: gh            # lin_aware's quadrature: gh (Gauss-Hermite) or ut
    max_iterations: 200
    time_limit: 0.0                     # [s], 0 = no limit
    frame_id: map

/**/tracker:
  ros__parameters:
    lqr_state_weight: [1.0]             # W_x = I (x, y, theta)
    lqr_control_weight: [0.1]           # W_u = 0.1 I (v, omega)
    measurement_timeout: 2.0            # [s]
    reset_robot_on_execute: true        # og-demo turns this off and resets with seeds itself
    filter: auto                        # the filter each plan names (slr for lin_aware)

/**/sim_robot:
  ros__parameters:
    scenario: diff_drive_range          # the defaults of the parameters not set above
    seed: 0
    simulate_noise: true
