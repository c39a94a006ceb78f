"""What the simulated robot decides per command and per state, without ROS.

The true system itself (:class:`~og_planner.core.execution.simulation.RobotSimulator`) is the
core's, shared with the offline Monte Carlo so that the same seeds draw the same random
numbers in the same order offline and through the ROS graph. Defined here, pure, so that
the node is a thin adapter: :func:`classify_command` (the lockstep protocol of
``docs/ARCHITECTURE.md``), :func:`check_workspace` (the bound on ``reset_robot`` states and
on the state a step would reach), :func:`check_command_bound` (the actuator limit),
:func:`planar_pose` (ground truth) and :class:`CollisionMonitor` (is the true robot in
collision with an obstacle). numpy only.
"""
from __future__ import annotations

import enum
from typing import Dict, Sequence, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.obstacles import ObstacleMap

__all__ = [
    'COMMAND_BOUND_ATOL',
    'COMMAND_BOUND_RTOL',
    'CollisionMonitor',
    'CommandAction',
    'check_command_bound',
    'check_workspace',
    'classify_command',
    'planar_pose',
]


class CommandAction(enum.Enum):
    """What the lockstep protocol does with a command (see :func:`classify_command`)."""

    #: The command belongs to the current step ``t``: apply it, become step ``t + 1``.
    APPLY = 'apply'
    #: The command of step ``t - 1`` again (already applied): re-publish the last outputs.
    RETRANSMISSION = 'retransmission'
    #: Any other step: ignore it (with a warning, counted).
    IGNORE = 'ignore'


def classify_command(current_step: int, command_step: int) -> CommandAction:
    """Classify a lockstep command by its step (``docs/ARCHITECTURE.md``, Lockstep protocol).

    Parameters
    ----------
    current_step : int
        The robot's step ``t`` (``0`` right after a reset).
    command_step : int
        ``ControlCommand.step`` of the received command.

    Returns
    -------
    CommandAction
        ``APPLY`` for ``command_step == t``, ``RETRANSMISSION`` for ``command_step == t - 1``
        (only when ``t >= 1``), ``IGNORE`` otherwise.
    """
    if command_step == current_step:
        return CommandAction.APPLY
    if current_step >= 1 and command_step == current_step - 1:
        return CommandAction.RETRANSMISSION
    return CommandAction.IGNORE


def check_workspace(state: Sequence[float], bound: float, field: str = 'state') -> np.ndarray:
    """Return ``state`` checked: finite, its position in the workspace ``|x|, |y| <= bound``.

    Parameters
    ----------
    state : sequence of float
        The state; its first two components are the planar position [m].
    bound : float
        The workspace bound [m] (``workspace_bound``).
    field : str, optional
        Name of the field in the error message.

    Returns
    -------
    ndarray
        The state as floats.

    Raises
    ------
    ProblemError
        Naming ``field``: a non-finite value, or a position component beyond ``bound``.
    """
    arr = np.asarray(state, dtype=float).reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ProblemError.for_field(field, arr, 'values must be finite')
    position = arr[:2]
    if np.any(np.abs(position) > bound):
        i = int(np.argmax(np.abs(position) > bound))
        raise ProblemError.for_field(
            field, arr, f'position {"xy"[i]} = {position[i]:.6g} is outside the workspace '
            f'|x|, |y| <= workspace_bound = {bound:g} m')
    return arr


#: Relative and absolute tolerance of the actuator limit: a command is refused when
#: ``||u||_2 > r_u (1 + COMMAND_BOUND_RTOL) + COMMAND_BOUND_ATOL`` (the tracker's clipped
#: commands and the solver's feasibility tolerance pass).
COMMAND_BOUND_RTOL = 1e-6
COMMAND_BOUND_ATOL = 1e-12


def check_command_bound(control: Sequence[float], bound: float) -> np.ndarray:
    """Return ``control`` checked against the actuator limit ``||u||_2 <= bound``.

    Parameters
    ----------
    control : sequence of float
        A finite control (already checked for its length and finiteness).
    bound : float
        ``control_bound`` r_u.

    Returns
    -------
    ndarray
        The control as floats.

    Raises
    ------
    ProblemError
        Naming ``values``: the norm exceeds ``bound`` beyond :data:`COMMAND_BOUND_RTOL`.
    """
    u = np.asarray(control, dtype=float).reshape(-1)
    with np.errstate(over='ignore'):
        norm = float(np.linalg.norm(u))
    if not norm <= bound * (1.0 + COMMAND_BOUND_RTOL) + COMMAND_BOUND_ATOL:
        raise ProblemError.for_field(
            'values', u, f'||u||_2 = {norm:.6g} exceeds the robot\'s control bound '
            f'control_bound = {bound:g}')
    return u


def planar_pose(state: Sequence[float], motion_model: str) -> Tuple[float, float, float]:
    """``(x, y, yaw)`` of a state: yaw is ``state[2]`` for the unicycle, 0 otherwise."""
    x = np.asarray(state, dtype=float).reshape(-1)
    yaw = float(x[2]) if motion_model == 'unicycle' else 0.0
    return float(x[0]), float(x[1]), yaw


class CollisionMonitor:
    """Whether the true robot is in collision, and how often it was (``/diagnostics``).

    The robot, a disc of ``robot_radius`` r, is in collision when its centre (the state's
    planar position) has clearance below 0 (:meth:`ObstacleMap.in_collision
    <og_planner.core.models.obstacles.ObstacleMap.in_collision>`). The simulation does not
    model contact: a robot in collision is not stopped, it is only reported (as the Monte
    Carlo counts collisions without stopping the runs).

    Parameters
    ----------
    obstacles : ObstacleMap
        The true system's obstacles (an empty map: never in collision).

    Attributes
    ----------
    in_collision : bool
        Whether the last state seen is in collision.
    clearance : float
        Its clearance [m] (``inf`` without obstacles or before a state was seen).
    collision_steps : int
        States seen in collision (since the node started).
    collisions : int
        Times the robot went from free to in collision (a reset in collision counts).
    """

    def __init__(self, obstacles: ObstacleMap) -> None:
        self.obstacles = obstacles
        self.in_collision = False
        self.clearance = float('inf')
        self.collision_steps = 0
        self.collisions = 0

    def update(self, state: Sequence[float]) -> bool:
        """Check the state ``state`` (its first two components: the position); ``True`` on entry.

        Returns
        -------
        bool
            True when the robot was free before and is in collision now (a new collision).
        """
        if self.obstacles.empty:
            return False
        position = np.asarray(state, dtype=float).reshape(-1)[:2]
        self.clearance = float(self.obstacles.clearance(position))
        was = self.in_collision
        self.in_collision = bool(self.clearance < 0.0)
        if self.in_collision:
            self.collision_steps += 1
            if not was:
                self.collisions += 1
        return self.in_collision and not was

    def values(self) -> Dict[str, str]:
        """Return the ``/diagnostics`` entries: ``{}`` without obstacles (nothing changes then)."""
        if self.obstacles.empty:
            return {}
        return {'obstacles': str(len(self.obstacles.obstacles)),
                'in_collision': str(self.in_collision),
                'clearance': f'{self.clearance:.6g}',
                'collision_steps': str(self.collision_steps),
                'collisions': str(self.collisions)}
