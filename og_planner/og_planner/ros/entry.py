"""The node executables' entry points: a signal during start-up ends the node cleanly.

``planner_node``, ``tracker_node``, ``recorder_node`` (and ``sim_robot_node``, through
``sim_robot.entry``) start here, not in their node modules: importing a node module
(rclpy, numpy, scipy, the core) takes one to two seconds, and a SIGINT then used to end
the process with a ``KeyboardInterrupt`` traceback and exit code -2 (issue 19). So
:func:`run_main` first makes SIGINT / SIGTERM only set a flag
(:meth:`og_planner.ros.processes.StopSignal.catch_early`), then imports the node module:
a signal during the imports exits 0 at once, one after them is taken over by the node's
:func:`og_planner.ros.node_runner.run_node`, which stops the node cleanly (exit 0).

What remains unprotected is the interpreter's own start and the console script's entry
point lookup, before this module runs (measured: docs/PLANNER_REQUESTS.md).

Imports the standard library and :mod:`og_planner.ros.processes` only (no rclpy, no
numpy), so it is quick to import.
"""
from __future__ import annotations

import gc
import importlib
import sys
from typing import Optional, Sequence

from og_planner.ros.processes import StopSignal

__all__ = ['EXIT_STOPPED_EARLY', 'planner_node', 'recorder_node', 'run_main', 'tracker_node']

#: Exit code of a node stopped by a signal before it started (a clean stop).
EXIT_STOPPED_EARLY = 0


def run_main(module: str, args: Optional[Sequence[str]] = None) -> int:
    """Import ``module`` with SIGINT / SIGTERM caught, then return ``module.main(args)``.

    Parameters
    ----------
    module : str
        The node module (it has ``main(args=None) -> int``).
    args : sequence of str, optional
        Passed to ``main`` (default: ``None``, rclpy reads ``sys.argv``).

    Returns
    -------
    int
        :data:`EXIT_STOPPED_EARLY` when a signal arrived during the imports, else the code
        of ``main``.
    """
    StopSignal.catch_early()
    main = importlib.import_module(module).main
    if StopSignal.caught_early():
        sys.stderr.write(f'{module}: stopped by a signal during start-up\n')
        return EXIT_STOPPED_EARLY
    code = main(args)
    # The process ends: the interpreter's last garbage collection over scipy's and rclpy's
    # objects (about 0.5 s) would only delay the exit, so a node ends within 1 s of a signal.
    gc.freeze()
    return code


def planner_node() -> int:
    """Entry point of ``planner_node`` (:func:`og_planner.planner.node.main`)."""
    return run_main('og_planner.planner.node')


def tracker_node() -> int:
    """Entry point of ``tracker_node`` (:func:`og_planner.tracker.node.main`)."""
    return run_main('og_planner.tracker.node')


def recorder_node() -> int:
    """Entry point of ``recorder_node`` (:func:`og_planner.recorder.node.main`)."""
    return run_main('og_planner.recorder.node')
