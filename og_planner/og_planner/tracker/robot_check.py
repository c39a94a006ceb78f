"""Whether an ``execute`` goal's plan describes the robot it is about to drive.

:func:`robot_mismatch` compares the plan's problem (and its prior) with the robot's latched
``robot_info`` (``og_interfaces_msgs/RobotInfo``, published by ``sim_robot``) and returns
every difference as one reason (``None``: they match). A plan that assumes another robot is
not executed: its estimate would be consistent with a system that is not there (a plan
whose landmarks are moved by 3 m executed "successfully" 2.99 m off, mean NEES 2757).

Compared, each number within :data:`MATCH_RTOL` relative (and :data:`MATCH_ATOL` absolute)
tolerance (the nodes read the same parameter files, so a match is exact up to round-off):

- the motion model, the state and control dimensions, the observation model;
- the landmarks: the set of ids and the position of each id;
- the noises: ``measurement_noise`` (sigma_nu), ``distance_noise_coeff`` (c) and the
  process noise ``Sigma_omega`` (n x n);
- the prior ``N(x_0, P_0)`` of a plan that starts at step 0 (``start_step`` 0):
  ``beliefs[0]`` against the robot's ``start_mean`` and ``initial_covariance``, which
  ``reset_robot`` draws ``x_0`` from (a replan's plan starts from a live belief: not
  compared);
- the bounds: the plan's control bound ``r_u`` at most the robot's ``control_bound`` (the
  robot refuses commands above it), the goal (its centre and ``goal_radius``) and the
  plan's means within the workspace ``|x|, |y| <= workspace_bound``.

Not checked (the message does not carry them): the unicycle's ``motion_params`` and the
robot's noise switch (``simulate_noise``). No rclpy import.
"""
from __future__ import annotations

from typing import Any, List, Optional

import numpy as np

from og_interfaces_msgs.msg import RobotInfo

from og_planner.core.models.errors import format_value

__all__ = ['MATCH_ATOL', 'MATCH_RTOL', 'robot_mismatch']

#: Relative tolerance of every compared number.
MATCH_RTOL = 1e-6
#: Absolute tolerance of every compared number (for values near 0).
MATCH_ATOL = 1e-9


def _close(a: Any, b: Any) -> bool:
    """Test ``|a - b| <= MATCH_ATOL + MATCH_RTOL max(|a|, |b|)`` elementwise (same shapes)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        return False
    with np.errstate(over='ignore', invalid='ignore'):
        bound = MATCH_ATOL + MATCH_RTOL * np.maximum(np.abs(x), np.abs(y))
        return bool(np.all(np.abs(x - y) <= bound))


def _compare(diffs: List[str], name: str, plan: Any, robot: Any, n: Optional[int] = None
             ) -> None:
    """Append ``name``'s difference to ``diffs`` (``robot`` reshaped to ``n x n`` if given)."""
    robot_arr = np.asarray(robot, dtype=float)
    if n is not None:
        if robot_arr.size != n * n:
            diffs.append(f'{name}: the robot publishes {robot_arr.size} values, not {n * n}')
            return
        robot_arr = robot_arr.reshape(n, n)
    if not _close(plan, robot_arr):
        diffs.append(f'{name} {format_value(np.asarray(plan, dtype=float), 80)} (robot: '
                     f'{format_value(robot_arr, 80)})')


def _landmark_diffs(problem: Any, info: RobotInfo) -> List[str]:
    """Compare the landmark ids, then the position of each common id."""
    ids = [int(i) for i in np.asarray(problem.landmark_ids).reshape(-1)]
    positions = np.asarray(problem.landmarks, dtype=float).reshape(-1, 2)
    robot = {int(lm.id): (float(lm.position.x), float(lm.position.y)) for lm in info.landmarks}
    if sorted(ids) != sorted(robot):
        return [f'landmark ids {format_value(sorted(ids), 60)} (robot: '
                f'{format_value(sorted(robot), 60)})']
    moved = [(i, p, robot[i]) for i, p in zip(ids, positions) if not _close(p, robot[i])]
    if not moved:
        return []
    i, p, q = moved[0]
    return [f'landmark positions: {len(moved)} of {len(ids)} differ, e.g. landmark {i} at '
            f'({p[0]:.6g}, {p[1]:.6g}) (robot: ({q[0]:.6g}, {q[1]:.6g}), '
            f'{float(np.hypot(p[0] - q[0], p[1] - q[1])):.3g} m apart)']


def _bound_diffs(problem: Any, info: RobotInfo, states: Optional[np.ndarray]) -> List[str]:
    """Compare the control bound, the goal and the plan's means with the robot's bounds."""
    diffs = []
    r_u, robot_r_u = float(problem.control_bound), float(info.control_bound)
    if not r_u <= robot_r_u * (1.0 + MATCH_RTOL) + MATCH_ATOL:
        diffs.append(f'control bound r_u = {r_u:g} above the robot\'s control_bound = '
                     f'{robot_r_u:g} (it would refuse the commands)')
    bound = float(info.workspace_bound)
    radius = float(problem.goal_radius)
    if not radius <= bound:
        diffs.append(f'goal_radius = {radius:g} beyond the workspace (workspace_bound = '
                     f'{bound:g} m)')
    goal = np.asarray(problem.goal, dtype=float).reshape(-1)[:2]
    if not np.all(np.abs(goal) <= bound):
        diffs.append(f'goal {format_value(goal)} outside the workspace |x|, |y| <= '
                     f'{bound:g} m')
    if states is not None and len(states):
        pos = np.abs(np.asarray(states, dtype=float)[:, :2])
        outside = np.any(pos > bound, axis=1)
        if np.any(outside):
            t = int(np.argmax(outside))
            diffs.append(f'trajectory.beliefs[{t}].mean {format_value(states[t], 60)} outside '
                         f'the workspace |x|, |y| <= {bound:g} m')
    return diffs


def robot_mismatch(problem: Any, info: RobotInfo, states: Optional[np.ndarray] = None,
                   covariances: Optional[np.ndarray] = None, start_step: int = 0
                   ) -> Optional[str]:
    """How the plan differs from the robot's ``robot_info`` (``None``: it matches).

    Parameters
    ----------
    problem : PlanningProblem
        The plan's problem (``BeliefTrajectory.problem``).
    info : RobotInfo
        The robot's latest ``robot_info``.
    states, covariances : ndarray, optional
        The plan's means ``(K+1, n)`` and covariances ``(K+1, n, n)``: ``[0]`` is compared
        with the robot's prior (when ``start_step`` is 0), the means with the workspace.
    start_step : int, optional
        ``BeliefTrajectory.start_step`` of the plan.

    Returns
    -------
    str or None
        ``"the plan does not match the robot (robot_info revision R): <differences>"``,
        the differences joined by ``"; "`` (module docstring: what and how).
    """
    motion = problem.motion()
    diffs: List[str] = []
    if problem.motion_model != info.motion_model:
        diffs.append(f'motion model {problem.motion_model!r} (robot: {info.motion_model!r})')
    if motion.n_x != info.state_dim:
        diffs.append(f'state dimension {motion.n_x} (robot: {info.state_dim})')
    if motion.n_u != info.control_dim:
        diffs.append(f'control dimension {motion.n_u} (robot: {info.control_dim})')
    if problem.observation_model != info.observation_model:
        diffs.append(f'observation model {problem.observation_model!r} '
                     f'(robot: {info.observation_model!r})')
    diffs += _landmark_diffs(problem, info)
    if not diffs:  # the same system: its noises, prior and bounds
        n = motion.n_x
        _compare(diffs, 'measurement_noise', problem.measurement_noise, info.measurement_noise)
        _compare(diffs, 'distance_noise_coeff', problem.distance_coeff,
                 info.distance_noise_coeff)
        _compare(diffs, 'process_noise', problem.process_noise, info.process_noise, n)
        if states is not None and covariances is not None and int(start_step) == 0:
            _compare(diffs, 'prior mean (trajectory.beliefs[0].mean vs start_mean)', states[0],
                     info.start_mean)
            _compare(diffs, 'prior covariance (trajectory.beliefs[0].covariance vs '
                     'initial_covariance)', covariances[0], info.initial_covariance, n)
        diffs += _bound_diffs(problem, info, states)
    if not diffs:
        return None
    return ('the plan does not match the robot (robot_info revision '
            f'{info.revision}): ' + '; '.join(diffs))

