"""The planner node: the ``plan`` service and ``plan_trajectory`` action over the core.

* :mod:`.node` — :class:`~.node.PlannerNode` and its ``main``;
* :mod:`.settings` — its parameters and the request they make of the core;
* :mod:`.workers`, :mod:`.worker` — the pool of solver processes and one worker;
* :mod:`.budget` — the memory a request needs, estimated before it is solved.
"""
