# Defaults of the simulated robot (node `sim_robot`, executable `sim_robot_node`).
# Run: sim_robot_node --ros-args --params-file <this file>
# The shared problem file og_planner/config/paper_range_squared.yaml (under `/**`) sets the
# problem parameters for every node; a later --params-file or -p wins. `/**/sim_robot`:
# the node in any namespace.
/**/sim_robot:
  ros__parameters:
    # The true system (start-up only): a bundled scenario (paper_range_squared, paper_range,
    # paper_range_low_noise) or a problem-file path. Its values are the defaults of the
    # problem parameters motion_model, observation_model, start_mean, initial_covariance,
    # process_noise, measurement_noise, distance_noise_coeff, landmark_ids and
    # landmark_positions (the planner's names; matrices flat, row-major; write floats as
    # 0.0; an empty array or string = the scenario's value). They are deliberately not set
    # here, so that this file never masks the shared problem file. So are the obstacle
    # parameters obstacle_discs, obstacle_walls, obstacle_polygon_sizes,
    # obstacle_polygon_vertices, robot_radius and collision_probability (defaults the
    # scenario's; taken as given, [] = no obstacles): the robot reports when it is in
    # collision (/diagnostics: in_collision, clearance, collision_steps, collisions), it is
    # not stopped, and a change of them does not reset it.
    scenario: paper_range_squared
    # Seed (>= 0) of the generator at start-up (x_0, then per step omega, then nu);
    # a change reseeds and resets the robot.
    seed: 0
    # lockstep: one plan step per ControlCommand on `cmd` for the current step (deterministic,
    # default); timed: a base driver - cmd_vel held (zeroed after cmd_timeout s without
    # one), integrated every 1/rate_hz s of the node's time as a fraction of a plan step
    # (process noise fraction * Sigma_w), odom / TF odom -> base_link at odom_rate, range
    # (and range_squared) measurements at range_rate, bearings at bearing_rate, each
    # stamped with its sample time.
    mode: lockstep
    rate_hz: 50.0
    # The plan's step rate [Hz]: the single integrator's u = cmd_vel (linear.x, linear.y) /
    # control_rate; the unicycle's step is its dt (v = linear.x, omega = angular.z).
    control_rate: 20.0
    # cmd_vel is geometry_msgs/TwistStamped (true) or Twist (false); start-up only.
    cmd_vel_stamped: true
    cmd_timeout: 0.5
    odom_rate: 50.0
    range_rate: 10.0
    bearing_rate: 5.0
    # Std devs of the odometry's twist: v [m/s] and omega [rad/s] (unicycle) or v_x, v_y.
    odom_twist_noise: [0.01, 0.01]
    # Publish /clock (simulated time from 0, real_time_factor s per wall-clock s, at
    # clock_rate) and stamp everything with it; start-up only. Give the other nodes
    # use_sim_time: true then.
    publish_clock: false
    clock_rate: 100.0
    real_time_factor: 1.0
    # false: x_0 = start_mean, no process, measurement or odometry noise (variances still
    # reported).
    simulate_noise: true
    # Prepended to every frame id below (e.g. "robot1/"), so that robots in namespaces do not
    # collide on the global /tf.
    frame_prefix: ""
    frame_id: map             # of ground_truth (the truth is never on /tf)
    odom_frame_id: odom       # the odometry's frame: /tf odom -> base_link
    sensor_frame_id: base_link
