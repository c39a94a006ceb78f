"""The tracker node: executes a plan with LQG feedback and an EKF (the ``execute`` action).

* :mod:`.node` — :class:`~.node.TrackerNode` and its ``main``;
* :mod:`.parameters` — its parameters;
* :mod:`.goals` — a goal's checks and the execution record;
* :mod:`.replanning` — replanning through the planner's ``plan`` service;
* :mod:`.diagnostics` — ``/diagnostics`` of the tracker;
* :mod:`.lockstep` — the lockstep link to the simulated robot.
"""
