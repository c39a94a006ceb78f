# The launch argument sim_mode of demo.launch.py, as a node-specific key of sim_robot.
# The launch file passes this file (its $(var sim_mode) substituted) after params_file:
# a `/**/sim_robot` key of a later file beats the same key of an earlier one, whereas a
# `/**` key (what a launch_ros parameter dict becomes) loses against `/**/sim_robot` in
# any file (issue 17: `sim_mode:=timed` had no effect). Not for use on its own.
/**/sim_robot:
  ros__parameters:
    mode: $(var sim_mode)
