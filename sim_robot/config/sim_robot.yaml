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
    # here, so that this file never masks the shared problem file.
    scenario: paper_range_squared
    # Seed (>= 0) of the generator at start-up (x_0, then per step omega, then nu);
    # a change reseeds and resets the robot.
    seed: 0
    # lockstep: one step per control command of the current step (deterministic, default);
    # timed: a step every 1/rate_hz seconds with the last command (zero before any).
    mode: lockstep
    rate_hz: 10.0
    # false: x_0 = start_mean, no process or measurement noise (variances still reported).
    simulate_noise: true
    frame_id: map
    sensor_frame_id: base_link
