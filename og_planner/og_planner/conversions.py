"""Conversions between og_interfaces_msgs messages and the planning core's objects.

The nodes are thin adapters: they call these functions to turn a message into the
core's arrays and :class:`~og_planner.core.problem.PlanningProblem`, and a core result
back into a message. Every conversion of a request validates shapes and finiteness and
raises :class:`~og_planner.core.errors.ProblemError` naming the field — never a numpy
traceback. Matrices travel row-major in flat ``float64[]`` fields.

No rclpy import here (message classes only).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional, Sequence, Tuple

import numpy as np

from og_interfaces_msgs.msg import BeliefState, BeliefTrajectory, Landmark
from og_interfaces_msgs.msg import PlanningProblem as PlanningProblemMsg

from og_planner.core.errors import ProblemError
from og_planner.core.problem import PlanningProblem

#: The frame of plans, beliefs and landmarks (REP-105).
MAP_FRAME = 'map'


def vector(values: Sequence[float], field: str, length: Optional[int] = None) -> np.ndarray:
    """A finite float vector from a message array; ``ProblemError`` names ``field``."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if length is not None and arr.size != length:
        raise ProblemError(f'{field}: expected {length} values, got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f'{field}: values must be finite, got {arr.tolist()}')
    return arr


def matrix(values: Sequence[float], field: str, rows: int, cols: Optional[int] = None) -> np.ndarray:
    """A finite ``rows x cols`` matrix from a row-major message array."""
    cols = rows if cols is None else cols
    arr = vector(values, field)
    if arr.size != rows * cols:
        raise ProblemError(
            f'{field}: expected {rows}x{cols} = {rows * cols} row-major values, got {arr.size}')
    return arr.reshape(rows, cols)


def square_matrix(values: Sequence[float], field: str) -> np.ndarray:
    """A finite square matrix whose size follows from the number of values."""
    arr = vector(values, field)
    n = int(round(np.sqrt(arr.size)))
    if n * n != arr.size or n == 0:
        raise ProblemError(f'{field}: {arr.size} values do not form a square matrix')
    return arr.reshape(n, n)


def flat(array: np.ndarray) -> list:
    """Row-major list of floats for a message array."""
    return [float(v) for v in np.asarray(array, dtype=float).reshape(-1)]


def problem_from_msg(msg: PlanningProblemMsg, defaults: PlanningProblem) -> PlanningProblem:
    """The problem of a request: each empty / zero field takes ``defaults``' value.

    The result is validated (:meth:`PlanningProblem.validate`).
    """
    changes = {}
    if len(msg.start_mean):
        changes['start_mean'] = vector(msg.start_mean, 'problem.start_mean')
    if len(msg.initial_covariance):
        changes['initial_covariance'] = square_matrix(msg.initial_covariance,
                                                      'problem.initial_covariance')
    if len(msg.goal):
        changes['goal'] = vector(msg.goal, 'problem.goal', 2)
    if msg.goal_radius != 0.0:
        changes['goal_radius'] = float(msg.goal_radius)
    if msg.horizon != 0:
        changes['horizon'] = int(msg.horizon)
    if msg.control_bound != 0.0:
        changes['control_bound'] = float(msg.control_bound)
    if len(msg.control_weight):
        changes['control_weight'] = square_matrix(msg.control_weight, 'problem.control_weight')
    if len(msg.process_noise):
        changes['process_noise'] = square_matrix(msg.process_noise, 'problem.process_noise')
    if msg.measurement_noise != 0.0:
        changes['measurement_noise'] = float(msg.measurement_noise)
    if msg.distance_noise_coeff != 0.0:
        changes['distance_coeff'] = float(msg.distance_noise_coeff)
    if msg.motion_model:
        changes['motion_model'] = str(msg.motion_model)
    if msg.observation_model:
        changes['observation_model'] = str(msg.observation_model)
    if len(msg.landmarks):
        changes['landmarks'] = np.array(
            [[lm.position.x, lm.position.y] for lm in msg.landmarks], dtype=float)
        changes['landmark_ids'] = np.array([int(lm.id) for lm in msg.landmarks], dtype=int)
        if not np.all(np.isfinite(changes['landmarks'])):
            raise ProblemError(f'problem.landmarks: positions must be finite, got '
                               f'{changes["landmarks"].tolist()}')
    changed_shape = {'start_mean', 'horizon', 'motion_model', 'goal'} & set(changes)
    if changed_shape:
        # The default initial path belongs to the default problem only.
        changes['initial_controls'] = None
    problem = replace(defaults, **changes)
    problem.validate()
    return problem


def problem_to_msg(problem: PlanningProblem) -> PlanningProblemMsg:
    """A fully filled-in problem message."""
    msg = PlanningProblemMsg()
    msg.start_mean = flat(problem.start_mean)
    msg.initial_covariance = flat(problem.initial_covariance)
    msg.goal = flat(problem.goal)
    msg.goal_radius = float(problem.goal_radius)
    msg.horizon = int(problem.horizon)
    msg.control_bound = float(problem.control_bound)
    msg.control_weight = flat(problem.control_weight)
    msg.process_noise = flat(problem.process_noise)
    msg.measurement_noise = float(problem.measurement_noise)
    msg.distance_noise_coeff = float(problem.distance_coeff)
    msg.motion_model = str(problem.motion_model)
    msg.observation_model = str(problem.observation_model)
    landmarks = []
    for lid, pos in zip(np.asarray(problem.landmark_ids).reshape(-1),
                        np.asarray(problem.landmarks, dtype=float).reshape(-1, 2)):
        lm = Landmark()
        lm.id = int(lid)
        lm.position.x, lm.position.y = float(pos[0]), float(pos[1])
        landmarks.append(lm)
    msg.landmarks = landmarks
    return msg


def belief_to_msg(mean: np.ndarray, covariance: np.ndarray, step: int, stamp=None,
                  frame_id: str = MAP_FRAME) -> BeliefState:
    """A belief message; ``stamp`` is a ``builtin_interfaces/Time`` (default: zero)."""
    msg = BeliefState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.step = int(step)
    msg.mean = flat(mean)
    msg.covariance = flat(covariance)
    return msg


def belief_from_msg(msg: BeliefState, field: str = 'belief') -> Tuple[np.ndarray, np.ndarray]:
    """``(mean, covariance)`` of a belief message, validated for shape and finiteness."""
    mean = vector(msg.mean, f'{field}.mean')
    cov = matrix(msg.covariance, f'{field}.covariance', mean.size)
    return mean, cov


def trajectory_to_msg(problem: PlanningProblem, states: np.ndarray, covariances: np.ndarray,
                      controls: np.ndarray, objective: str, measure: Optional[str] = None,
                      stamp=None) -> BeliefTrajectory:
    """A belief-trajectory message: K+1 beliefs (x^p_t, P+_t) and K controls."""
    states = np.asarray(states, dtype=float)
    controls = np.asarray(controls, dtype=float)
    msg = BeliefTrajectory()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = MAP_FRAME
    msg.problem = problem_to_msg(problem)
    msg.objective = objective
    msg.og_measure = measure or ''
    msg.state_dim = int(states.shape[1])
    msg.control_dim = int(controls.shape[1])
    msg.beliefs = [belief_to_msg(x, p, t, stamp) for t, (x, p) in enumerate(zip(states, covariances))]
    msg.controls = flat(controls)
    return msg


def trajectory_from_msg(msg: BeliefTrajectory, defaults: Optional[PlanningProblem] = None
                        ) -> Tuple[PlanningProblem, np.ndarray, np.ndarray, np.ndarray]:
    """``(problem, states (K+1,n), covariances (K+1,n,n), controls (K,m))`` of a plan.

    Raises ``ProblemError`` naming the field when the message is malformed.
    """
    if defaults is None:
        # A trajectory carries its full problem: every field must be present.
        problem = _problem_from_full_msg(msg.problem)
    else:
        problem = problem_from_msg(msg.problem, defaults)
    if not msg.beliefs:
        raise ProblemError('trajectory.beliefs: empty (a plan has K + 1 beliefs)')
    beliefs = [belief_from_msg(b, f'trajectory.beliefs[{i}]') for i, b in enumerate(msg.beliefs)]
    n = beliefs[0][0].size
    if any(m.size != n for m, _ in beliefs):
        raise ProblemError('trajectory.beliefs: means of different lengths')
    states = np.array([m for m, _ in beliefs])
    covs = np.array([c for _, c in beliefs])
    k = len(beliefs) - 1
    if k < 1:
        raise ProblemError('trajectory.beliefs: need at least 2 beliefs (K >= 1)')
    m = int(msg.control_dim) or (len(msg.controls) // k if k else 0)
    controls = matrix(msg.controls, 'trajectory.controls', k, m)
    if problem.horizon != k:
        raise ProblemError(f'trajectory: problem.horizon = {problem.horizon} but '
                           f'{len(beliefs)} beliefs (K + 1 = {k + 1})')
    return problem, states, covs, controls


def _problem_from_full_msg(msg: PlanningProblemMsg) -> PlanningProblem:
    """Problem from a message in which every field is filled in."""
    mean = vector(msg.start_mean, 'problem.start_mean')
    if mean.size == 0:
        raise ProblemError('problem.start_mean: empty')
    lms = np.array([[lm.position.x, lm.position.y] for lm in msg.landmarks], dtype=float)
    problem = PlanningProblem(
        start_mean=mean,
        initial_covariance=square_matrix(msg.initial_covariance, 'problem.initial_covariance'),
        goal=vector(msg.goal, 'problem.goal', 2),
        goal_radius=float(msg.goal_radius),
        horizon=int(msg.horizon),
        control_bound=float(msg.control_bound),
        control_weight=(square_matrix(msg.control_weight, 'problem.control_weight')
                        if len(msg.control_weight) else np.zeros((2, 2))),
        process_noise=square_matrix(msg.process_noise, 'problem.process_noise'),
        measurement_noise=float(msg.measurement_noise),
        motion_model=str(msg.motion_model),
        observation_model=str(msg.observation_model),
        landmarks=lms.reshape(-1, 2),
        landmark_ids=np.array([int(lm.id) for lm in msg.landmarks], dtype=int),
        distance_coeff=float(msg.distance_noise_coeff),
    )
    problem.validate()
    return problem
