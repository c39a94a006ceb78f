"""Conversions between og_interfaces_msgs messages and the planning core's objects.

The nodes are thin adapters: they call these functions to turn a message into the
core's arrays and :class:`~og_planner.core.models.problem.PlanningProblem`, and a core result
back into a message. Every conversion of a request validates shapes and finiteness and
raises :class:`~og_planner.core.models.errors.ProblemError` naming the field — never a numpy
traceback. Matrices travel row-major in flat ``float64[]`` fields. The accepted ranges are
the core's (:mod:`og_planner.core.models.problem`: horizon <= 10000, <= 200 landmarks with ids in
``[0, 2**31 - 1]``, magnitudes <= 1e6, ...), checked by
:meth:`~og_planner.core.models.problem.PlanningProblem.validate` before a value sizes anything;
error messages quote a bounded prefix of a bad value
(:func:`~og_planner.core.models.errors.format_value`).

``/estimate`` (:func:`pose_with_covariance_to_msg`) gives the pose axes the model does not
estimate the variance :data:`UNESTIMATED_VARIANCE` (1e6), not 0.

No rclpy import here (message classes only).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from geometry_msgs.msg import PoseWithCovarianceStamped
from og_interfaces_msgs.msg import (
    BeliefComponent,
    BeliefState,
    BeliefTrajectory,
    Landmark,
    RangeMeasurement,
)
from og_interfaces_msgs.msg import Obstacle as ObstacleMsg
from og_interfaces_msgs.msg import PlanningProblem as PlanningProblemMsg

from og_planner.core.models.checks import finite_array
from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.filters import FILTERS, check_filter
from og_planner.core.models.geometry import yaw_to_quaternion
from og_planner.core.models.obstacles import (
    DEFAULT_COLLISION_PROBABILITY,
    MAX_OBSTACLES,
    MAX_VERTICES,
    ConvexPolygon,
    Disc,
    Obstacle,
)
from og_planner.core.models.problem import PlanningProblem
from og_planner.ros.field_values import (
    flat,
    matrix,
    motion_params_with_time_step,
    square_matrix,
    time_step_of,
    validate_renamed,
    vector,
)

#: The frame of plans, beliefs and landmarks (REP-105).
MAP_FRAME = 'map'


def problem_from_msg(msg: PlanningProblemMsg, defaults: PlanningProblem) -> PlanningProblem:
    """Build the problem of a request: each empty / zero field takes ``defaults``' value.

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
    if msg.time_step != 0.0 or 'motion_model' in changes:
        changes['motion_params'] = motion_params_with_time_step(
            changes.get('motion_model', defaults.motion_model), defaults.motion_params,
            float(msg.time_step))
    if msg.observation_model:
        changes['observation_model'] = str(msg.observation_model)
    if msg.bearing_noise != 0.0:
        changes['bearing_noise'] = float(msg.bearing_noise)
    if len(msg.landmarks):
        (changes['landmarks'], changes['landmark_ids'],
         changes['landmark_covariances']) = landmarks_from_msg(msg.landmarks)
    if len(msg.obstacles):
        changes['obstacles'] = obstacles_from_msg(msg.obstacles)
    if msg.robot_radius != 0.0:
        changes['robot_radius'] = float(msg.robot_radius)
    if msg.collision_probability != 0.0:
        changes['collision_probability'] = float(msg.collision_probability)
    changed_shape = {'start_mean', 'horizon', 'motion_model', 'goal'} & set(changes)
    if changed_shape:
        # The default initial path belongs to the default problem only.
        changes['initial_controls'] = None
    problem = replace(defaults, **changes)
    validate_renamed(problem, _MSG_FIELDS)
    return problem


def initial_guess_from_msg(values: Sequence[float], problem: PlanningProblem,
                           field: str = 'initial_guess') -> np.ndarray:
    """Read a request's initial guess: ``K x m`` row-major values, validated by the core.

    ``problem`` must be validated already (its ``horizon`` sizes the guess). The guess
    is checked as the problem's ``initial_controls`` (shape, finite, magnitudes).

    Raises
    ------
    ProblemError
        Naming ``field``.
    """
    controls = matrix(values, field, int(problem.horizon), problem.motion().n_u)
    validate_renamed(replace(problem, initial_controls=controls), {'initial_controls': field})
    return controls


def problem_to_msg(problem: PlanningProblem) -> PlanningProblemMsg:
    """Build a fully filled-in problem message."""
    msg = PlanningProblemMsg()
    for name, convert in _TO_MSG.items():
        setattr(msg, _MSG_FIELDS[name].removeprefix('problem.'), convert(getattr(problem, name)))
    msg.time_step = time_step_of(problem)
    msg.landmarks = landmarks_to_msg(problem)
    msg.obstacles = obstacles_to_msg(problem.obstacles)
    msg.robot_radius = float(problem.robot_radius)
    msg.collision_probability = float(problem.collision_probability)
    return msg


def obstacles_to_msg(obstacles: Sequence[Obstacle]) -> List[ObstacleMsg]:
    """Build the obstacle messages of a problem's obstacles (``PlanningProblem.obstacles``).

    A :class:`~og_planner.core.models.obstacles.Disc` becomes ``type = DISC`` with its
    centre and radius, a :class:`~og_planner.core.models.obstacles.ConvexPolygon`
    ``type = POLYGON`` with its (counter-clockwise) corners flat ``x0, y0, x1, y1, ...``.
    Every value is a float64 of the message: :func:`obstacles_from_msg` gives the same
    obstacles back exactly.
    """
    out = []
    for obstacle in obstacles:
        msg = ObstacleMsg()
        if isinstance(obstacle, Disc):
            msg.type = ObstacleMsg.DISC
            msg.center_x, msg.center_y = (float(v) for v in obstacle.center)
            msg.radius = float(obstacle.radius)
        else:
            msg.type = ObstacleMsg.POLYGON
            msg.vertices = flat(obstacle.vertices)
        out.append(msg)
    return out


def obstacles_from_msg(obstacles: Sequence[ObstacleMsg], field: str = 'problem.obstacles'
                       ) -> Tuple[Obstacle, ...]:
    """Return the core's obstacles of obstacle messages (``Obstacle.msg``), each checked.

    At most :data:`~og_planner.core.models.obstacles.MAX_OBSTACLES`; a disc needs a finite
    centre and a radius in ``(0, 1e6]`` and no corners, a polygon 3 to
    :data:`~og_planner.core.models.obstacles.MAX_VERTICES` corners (an even count of
    values) of a strictly convex outline and no radius (the core's checks:
    :mod:`og_planner.core.models.obstacles`).

    Raises
    ------
    ProblemError
        Naming ``<field>[i].<member>`` (``problem.obstacles[2].vertices``) and its value.
    """
    if len(obstacles) > MAX_OBSTACLES:
        raise ProblemError(f'{field}: {len(obstacles)} obstacles; at most MAX_OBSTACLES = '
                           f'{MAX_OBSTACLES}', field=field)
    out = []
    for i, msg in enumerate(obstacles):
        name = f'{field}[{i}]'
        kind = int(msg.type)
        vertices = np.asarray(msg.vertices, dtype=float).reshape(-1)
        try:
            if kind == ObstacleMsg.DISC:
                if vertices.size:
                    raise ProblemError.for_field('vertices', vertices,
                                                 'must be empty for a disc (type DISC = 0)')
                out.append(Disc(np.array([msg.center_x, msg.center_y], dtype=float),
                                float(msg.radius)))
            elif kind == ObstacleMsg.POLYGON:
                if msg.radius != 0.0:
                    raise ProblemError.for_field('radius', msg.radius,
                                                 'must be 0 for a polygon (type POLYGON = 1)')
                if vertices.size % 2 or not 6 <= vertices.size <= 2 * MAX_VERTICES:
                    raise ProblemError.for_field(
                        'vertices', vertices, f'need 3 to {MAX_VERTICES} corners as flat '
                        f'x0, y0, x1, y1, ... (an even count of 6 to {2 * MAX_VERTICES} '
                        f'values), got {vertices.size} values')
                out.append(ConvexPolygon(vertices.reshape(-1, 2)))
            else:
                raise ProblemError.for_field('type', kind,
                                             'must be DISC (0) or POLYGON (1)')
        except ProblemError as err:
            raise ProblemError(f'{name}.{err}', field=f'{name}.{err.field}',
                               value=getattr(err, 'value', None)) from None
    return tuple(out)


def landmarks_to_msg(problem: PlanningProblem) -> List[Landmark]:
    """Build the landmark messages of a problem (``PlanningProblem.landmarks``, ``RobotInfo``).

    Each carries its id, its position and its covariance (row-major 2 x 2; all zeros when
    the problem's ``landmark_covariances`` is None: known exactly).
    """
    ids = np.asarray(problem.landmark_ids).reshape(-1)
    positions = np.asarray(problem.landmarks, dtype=float).reshape(-1, 2)
    covariances = (np.zeros((positions.shape[0], 2, 2)) if problem.landmark_covariances is None
                   else np.asarray(problem.landmark_covariances, dtype=float))
    landmarks = []
    for lid, pos, cov in zip(ids, positions, covariances):
        lm = Landmark()
        lm.id = int(lid)
        lm.position.x, lm.position.y = float(pos[0]), float(pos[1])
        lm.covariance = flat(cov)
        landmarks.append(lm)
    return landmarks


def landmarks_from_msg(landmarks: Sequence[Landmark], field: str = 'problem.landmarks'
                       ) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """``(positions (L, 2), ids (L,), covariances (L, 2, 2) or None)`` of landmark messages.

    The covariances are None when every ``covariance`` is all zeros (every landmark known
    exactly; :attr:`PlanningProblem.landmark_covariances`); a message decoded from a bag
    recorded before ``Landmark.covariance`` existed has none: zeros. Checked here: finite
    values only (the problem's validation checks the rest: symmetric PSD, isotropic for
    ``range_bearing``). The tracker's robot check compares a plan's landmarks with the
    robot's ``RobotInfo.landmarks`` through this too.

    Raises
    ------
    ProblemError
        Naming ``field`` (``<field>[i].covariance`` for a covariance).
    """
    positions = np.array([[lm.position.x, lm.position.y] for lm in landmarks],
                         dtype=float).reshape(-1, 2)
    finite_array(field, positions)
    ids = np.array([int(lm.id) for lm in landmarks], dtype=int)
    covariances = np.zeros((len(landmarks), 2, 2))
    for i, lm in enumerate(landmarks):
        values = getattr(lm, 'covariance', None)
        if values is not None:
            covariances[i] = matrix(values, f'{field}[{i}].covariance', 2)
    return positions, ids, (covariances if np.any(covariances) else None)


def _with_header(msg: Any, stamp: Any, frame_id: str) -> Any:
    """Return ``msg`` with ``header.frame_id`` set and ``header.stamp`` unless ``stamp`` is None.

    Without a stamp the header keeps its default, the zero time.
    """
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def belief_to_msg(mean: np.ndarray, covariance: np.ndarray, step: int, stamp=None,
                  frame_id: str = MAP_FRAME, components: Optional[Sequence[Any]] = None,
                  ambiguous: bool = False) -> BeliefState:
    """Build a belief message; ``stamp`` is a ``builtin_interfaces/Time`` (default: zero).

    Parameters
    ----------
    mean, covariance : array_like
        ``(n,)`` and ``(n, n)``: the belief (a mixture's moments).
    step : int
    stamp : builtin_interfaces/Time, optional
    frame_id : str
    components : (weights, means, covariances), optional
        A Gaussian mixture's components, ``(c,)``, ``(c, n)``, ``(c, n, n)``, in the order
        given (``BeliefState.components``; the tracker: heaviest first); None (default) or
        ``c = 0``: one Gaussian, no components.
    ambiguous : bool
        ``BeliefState.ambiguous``: a second mode carries weight.
    """
    msg = _with_header(BeliefState(), stamp, frame_id)
    msg.step = int(step)
    msg.mean = flat(mean)
    msg.covariance = flat(covariance)
    msg.ambiguous = bool(ambiguous)
    if components is not None:
        weights, means, covs = components
        msg.components = [BeliefComponent(weight=float(w), mean=flat(m), covariance=flat(p))
                          for w, m, p in zip(weights, means, covs)]
    return msg


def belief_from_msg(msg: BeliefState, field: str = 'belief') -> Tuple[np.ndarray, np.ndarray]:
    """``(mean, covariance)`` of a belief message, validated for shape and finiteness."""
    mean = vector(msg.mean, f'{field}.mean')
    cov = matrix(msg.covariance, f'{field}.covariance', mean.size)
    return mean, cov


#: How far from 1 the weights of a belief message's components may sum (round-off of the
#: sender's normalization; the Gaussian sum's is ~1e-16).
COMPONENT_WEIGHT_TOLERANCE = 1e-9


def components_from_msg(msg: BeliefState, field: str = 'belief'
                        ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(weights (c,), means (c, n), covariances (c, n, n))`` of a belief message's components.

    ``c = 0`` for one Gaussian and for a message without the field (rosbags decodes a bag
    recorded before issue 22 with the ``BeliefState`` definition the bag stores). Validated:
    every weight finite and in ``(0, 1]``, their sum 1 within
    :data:`COMPONENT_WEIGHT_TOLERANCE`, each mean of the belief's length ``n`` and each
    covariance ``n x n``, finite; a :class:`~og_planner.core.models.errors.ProblemError`
    names the field (``belief.components[2].covariance``).
    """
    n = len(msg.mean)
    items = list(getattr(msg, 'components', None) or ())
    weights = np.empty(len(items))
    means, covs = np.empty((len(items), n)), np.empty((len(items), n, n))
    for i, item in enumerate(items):
        name = f'{field}.components[{i}]'
        weights[i] = float(item.weight)
        if not 0.0 < weights[i] <= 1.0:  # (NaN fails too)
            raise ProblemError.for_field(f'{name}.weight', weights[i], 'must be in (0, 1]')
        means[i] = vector(item.mean, f'{name}.mean', n)
        covs[i] = matrix(item.covariance, f'{name}.covariance', n)
    if items and not abs(weights.sum() - 1.0) <= COMPONENT_WEIGHT_TOLERANCE:
        raise ProblemError.for_field(f'{field}.components', weights.tolist(),
                                     f'the weights sum to {weights.sum():.17g}, not 1')
    return weights, means, covs


def trajectory_to_msg(problem: PlanningProblem, states: np.ndarray, covariances: np.ndarray,
                      controls: np.ndarray, objective: str, measure: Optional[str] = None,
                      stamp=None, frame_id: str = MAP_FRAME,
                      filter_name: str = 'ekf', plan_id: str = '', revision: int = 0,
                      start_step: int = 0) -> BeliefTrajectory:
    """Build a belief-trajectory message: K+1 beliefs (x^p_t, P+_t) and K controls.

    ``frame_id`` (default ``map``) goes into the header of the trajectory and of each belief;
    ``filter_name`` (``BeliefTrajectory.filter``) is the filter the covariances assume
    (:attr:`og_planner.core.planning.plan_result.PlanResult.filter`); ``plan_id``, ``revision`` and
    ``start_step`` are the plan's identity (:func:`trajectory_identity`).
    """
    states = np.asarray(states, dtype=float)
    controls = np.asarray(controls, dtype=float)
    msg = _with_header(BeliefTrajectory(), stamp, frame_id)
    msg.problem = problem_to_msg(problem)
    msg.objective = objective
    msg.og_measure = measure or ''
    msg.state_dim = int(states.shape[1])
    msg.control_dim = int(controls.shape[1])
    msg.beliefs = [belief_to_msg(x, p, t, stamp, frame_id)
                   for t, (x, p) in enumerate(zip(states, covariances))]
    msg.controls = flat(controls)
    msg.filter = check_filter(filter_name).name
    msg.plan_id = check_plan_identity(plan_id, revision, start_step, 'plan_id')[0]
    msg.revision = int(revision)
    msg.start_step = int(start_step)
    return msg


#: Longest plan id accepted (``BeliefTrajectory.plan_id``, ``Plan.Request.plan_id``).
MAX_PLAN_ID_LENGTH = 64
_PLAN_ID_CHARS = frozenset('abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-')


def check_plan_identity(plan_id: str, revision: int, start_step: int,
                        field: str = 'plan_id') -> Tuple[str, int, int]:
    """Validate a plan identity ``(plan_id, revision, start_step)``.

    ``plan_id`` is empty (no identity: a new plan, or a bag recorded before the field) or
    1..:data:`MAX_PLAN_ID_LENGTH` characters of ``[A-Za-z0-9_.-]``; an empty id needs
    ``revision = start_step = 0``; ``revision`` and ``start_step`` are in ``[0, 2**32 - 1]``.

    Raises
    ------
    ProblemError
        Naming ``field`` (or ``revision`` / ``start_step`` next to it) and the value.
    """
    prefix = field[: -len('plan_id')] if field.endswith('plan_id') else ''
    plan_id = str(plan_id)
    if len(plan_id) > MAX_PLAN_ID_LENGTH or not set(plan_id) <= _PLAN_ID_CHARS:
        raise ProblemError.for_field(
            field, plan_id, f'a plan id is at most {MAX_PLAN_ID_LENGTH} characters of '
            '[A-Za-z0-9_.-]')
    for name, value in (('revision', revision), ('start_step', start_step)):
        if isinstance(value, bool) or int(value) != value or not 0 <= int(value) < 2**32:
            raise ProblemError.for_field(prefix + name, value, 'must be an integer in [0, 2^32)')
        if not plan_id and value:
            raise ProblemError.for_field(prefix + name, value,
                                         f'must be 0 when {field} is empty (a new plan)')
    return plan_id, int(revision), int(start_step)


def trajectory_identity(msg: BeliefTrajectory) -> Tuple[str, int, int]:
    """``(plan_id, revision, start_step)`` of a plan message (BeliefTrajectory.msg).

    A message of a bag recorded before the fields existed has none of them: ``('', 0, 0)``.
    """
    return (str(getattr(msg, 'plan_id', '')), int(getattr(msg, 'revision', 0)),
            int(getattr(msg, 'start_step', 0)))


def trajectory_filter(msg: BeliefTrajectory) -> str:
    """Return the filter a plan's covariances assume (``BeliefTrajectory.filter``).

    A message of a bag recorded before the field existed (decoded with that bag's own
    definition) has no ``filter`` attribute: it names none.

    Returns
    -------
    str
        The filter's name; ``""`` when the plan names none.

    Raises
    ------
    ProblemError
        Naming ``trajectory.filter``: not ``""`` nor one of
        :data:`og_planner.core.estimation.filters.FILTERS`.
    """
    name = str(getattr(msg, 'filter', ''))
    if name and name not in FILTERS:
        raise ProblemError.for_field('trajectory.filter', name,
                                     f'unknown filter; expected one of {FILTERS} (or empty)')
    return name


def trajectory_from_msg(msg: BeliefTrajectory, defaults: Optional[PlanningProblem] = None
                        ) -> Tuple[PlanningProblem, np.ndarray, np.ndarray, np.ndarray]:
    """``(problem, states (K+1,n), covariances (K+1,n,n), controls (K,m))`` of a plan.

    Raises ``ProblemError`` naming the field when the message is malformed (its ``filter``
    is checked too: :func:`trajectory_filter` gives it).
    """
    trajectory_filter(msg)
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
    lms, ids, covariances = landmarks_from_msg(msg.landmarks)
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
        # A bag recorded before the field existed has none: the model's default.
        motion_params=motion_params_with_time_step(
            str(msg.motion_model), {}, float(getattr(msg, 'time_step', 0.0))),
        landmarks=lms,
        landmark_ids=ids,
        distance_coeff=float(msg.distance_noise_coeff),
        # A bag recorded before the field existed has none: 0, unused by its models.
        bearing_noise=float(getattr(msg, 'bearing_noise', 0.0)),
        landmark_covariances=covariances,
        # A bag recorded before the fields existed has none: no obstacles.
        obstacles=obstacles_from_msg(getattr(msg, 'obstacles', ())),
        robot_radius=float(getattr(msg, 'robot_radius', 0.0)),
        # 0 (or a bag without the field): the default.
        collision_probability=(float(getattr(msg, 'collision_probability', 0.0))
                               or DEFAULT_COLLISION_PROBABILITY),
    )
    validate_renamed(problem, _MSG_FIELDS)
    return problem


# -- field names in error messages ------------------------------------------------------

#: Core field -> name of the message field that carries it (for request errors).
_MSG_FIELDS = {
    'start_mean': 'problem.start_mean',
    'initial_covariance': 'problem.initial_covariance',
    'goal': 'problem.goal',
    'goal_radius': 'problem.goal_radius',
    'horizon': 'problem.horizon',
    'control_bound': 'problem.control_bound',
    'control_weight': 'problem.control_weight',
    'process_noise': 'problem.process_noise',
    'measurement_noise': 'problem.measurement_noise',
    'distance_coeff': 'problem.distance_noise_coeff',
    'bearing_noise': 'problem.bearing_noise',
    'motion_model': 'problem.motion_model',
    'dt': 'problem.time_step',
    'motion_params': 'problem.time_step',
    'observation_model': 'problem.observation_model',
    'landmarks': 'problem.landmarks',
    'landmark_ids': 'problem.landmarks',
    # landmark_covariances[i] -> problem.landmarks[i].covariance (field_values.renamed_error)
    'landmark_covariances': 'problem.landmarks[].covariance',
    'obstacles': 'problem.obstacles',
    'robot_radius': 'problem.robot_radius',
    'collision_probability': 'problem.collision_probability',
    'initial_controls': 'initial_path (node parameter)',
}


#: Core field -> conversion to its message field (``_MSG_FIELDS``), for
#: :func:`problem_to_msg`; the landmarks are built apart.
_TO_MSG = {
    'start_mean': flat, 'initial_covariance': flat, 'goal': flat, 'goal_radius': float,
    'horizon': int, 'control_bound': float, 'control_weight': flat, 'process_noise': flat,
    'measurement_noise': float, 'distance_coeff': float, 'bearing_noise': float,
    'motion_model': str,
    'observation_model': str,
}


# -- measurements and estimates (tracker_node, sim_robot_node) ---------------------------

#: Frame of the range sensor's measurements.
SENSOR_FRAME = 'base_link'


def measurement_to_msg(step: int, model: str, landmark_ids: Sequence[int],
                       values: Sequence[float], variances: Sequence[float], stamp=None,
                       frame_id: str = SENSOR_FRAME) -> RangeMeasurement:
    """Build a ``RangeMeasurement`` of step ``step``: one value and variance per landmark id."""
    msg = _with_header(RangeMeasurement(), stamp, frame_id)
    msg.step = int(step)
    msg.model = str(model)
    msg.landmark_ids = [int(i) for i in np.asarray(landmark_ids).reshape(-1)]
    msg.values = flat(values)
    msg.variances = flat(variances)
    return msg


def measurement_from_msg(msg: RangeMeasurement
                         ) -> Tuple[int, str, np.ndarray, np.ndarray, np.ndarray]:
    """``(step, model, landmark_ids, values, variances)`` of a measurement, unvalidated.

    Values may be non-finite and lengths may disagree: the filter validates them
    (:meth:`og_planner.core.estimation.ekf.BeliefEKF.check_measurement`) and counts rejections.
    """
    return (int(msg.step), str(msg.model), np.asarray(msg.landmark_ids, dtype=int).reshape(-1),
            np.asarray(msg.values, dtype=float).reshape(-1),
            np.asarray(msg.variances, dtype=float).reshape(-1))


#: Variance given to the pose axes the planar model does not estimate (z, roll, pitch, and
#: yaw for the single integrator) in ``/estimate``: a large value says "unknown" (the
#: convention of robot_localization / robot_pose_ekf inputs, which inflate unmeasured axes;
#: a 0 would claim certainty). 1e6 (m^2 or rad^2) is far above any variance of a plan here
#: (the problem's covariances are bounded by ``MAX_VARIANCE`` = 1e6 at the start, and a
#: yaw variance above (2 pi)^2 already means "no information").
UNESTIMATED_VARIANCE = 1e6


def pose_with_covariance_to_msg(mean: np.ndarray, covariance: np.ndarray, stamp=None,
                                frame_id: str = MAP_FRAME, yaw_index: Optional[int] = None
                                ) -> PoseWithCovarianceStamped:
    """Convert a planar belief to ``geometry_msgs/PoseWithCovarianceStamped`` (REP-103).

    Position ``(mean[0], mean[1], 0)``. With ``yaw_index`` (2 for the unicycle's
    ``theta``) the orientation is the yaw quaternion and the yaw row/column (index 5 of
    the 6 x 6 covariance, order x, y, z, roll, pitch, yaw) is filled together with the
    x, y block. Without it (the single integrator: position only) the orientation is the
    identity and yaw is not estimated. Every axis that is not estimated (z, roll, pitch,
    and yaw without ``yaw_index``) gets the diagonal variance :data:`UNESTIMATED_VARIANCE`
    (1e6) and zero cross terms: a large variance marks it unknown (the robot_localization
    convention for unmeasured axes), where a 0 would claim it is known exactly. The x, y
    (and yaw) block is the belief's covariance. Other state components are dropped.
    """
    mean = np.asarray(mean, dtype=float).reshape(-1)
    cov = np.asarray(covariance, dtype=float).reshape(mean.size, mean.size)
    msg = _with_header(PoseWithCovarianceStamped(), stamp, frame_id)
    msg.pose.pose.position.x = float(mean[0])
    msg.pose.pose.position.y = float(mean[1])
    full = np.diag([0.0, 0.0] + [UNESTIMATED_VARIANCE] * 4)
    idx = [0, 1]
    src = [0, 1]
    if yaw_index is not None:
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = yaw_to_quaternion(float(mean[yaw_index]))
        idx.append(5)
        src.append(int(yaw_index))
    else:
        msg.pose.pose.orientation.w = 1.0
    full[np.ix_(idx, idx)] = cov[np.ix_(src, src)]
    msg.pose.covariance = flat(full)
    return msg
