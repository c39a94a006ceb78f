"""The ROS layer the nodes share: rclpy on one side, the core on the other.

* :mod:`.parameters` — declared parameters with descriptors, ranges and refusals;
* :mod:`.conversions`, :mod:`.problem_parameters`, :mod:`.field_values` — messages and
  parameters to and from core objects;
* :mod:`.refusals` — logging refused input once per kind;
* :mod:`.node_runner` — ``main()`` of every node (init, spin, clean shutdown);
* :mod:`.executors` — the tracker's multi-threaded executor;
* :mod:`.markers` — RViz paths and markers of a plan;
* :mod:`.processes` — starting and stopping the executables (``ros2 run`` without the CLI)
  and leasing ``ROS_DOMAIN_ID`` values.
"""
