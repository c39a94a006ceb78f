"""Entry point of ``sim_robot_node``: a signal during start-up ends it cleanly.

:func:`og_planner.ros.entry.run_main` imports :mod:`sim_robot.sim_robot_node` with SIGINT /
SIGTERM caught (exit 0, no traceback), then runs its ``main``.
"""
from __future__ import annotations

from og_planner.ros.entry import run_main

__all__ = ['main']


def main() -> int:
    """Entry point of ``sim_robot_node`` (:func:`sim_robot.sim_robot_node.main`)."""
    return run_main('sim_robot.sim_robot_node')
