"""The sim_robot node's parameters, as data: names, types, defaults, and their validation.

:func:`parameter_specs` lists every parameter the node declares (the node turns each
:class:`ParameterSpec` into a typed ROS parameter with a descriptor);
:func:`settings_from_parameters` turns a complete set of values into validated
:class:`SimRobotSettings` or raises :class:`~og_planner.core.models.errors.ProblemError` whose
message starts with the parameter's name. The node calls it at start-up and from its
``on_set_parameters`` callback, so a bad value is refused with that message.

Problem parameters: ``scenario`` (read-only, chosen at start-up:
:func:`og_planner.core.models.scenarios.load_scenario`, a bundled scenario name or a problem-file
path) gives the defaults of the true-system parameters
(:data:`og_planner.ros.problem_parameters.SYSTEM_PARAMETERS`, the names and meaning of
``docs/ARCHITECTURE.md``, shared with planner_node): each is declared with the scenario's
value, and an empty array or string again means "the scenario's". They are turned into a
problem by :func:`og_planner.ros.problem_parameters.problem_from_parameters` — the planner's own
conversion — so that both nodes read the same parameters the same way. The planner-only
fields the robot does not have (goal, horizon, control bound and weight, initial path) are
taken from the scenario, with the goal put at the start and no initial path, so that they
always pass the problem's validation: only the true system is checked. ``control_bound``
(the planner's name and range, default the scenario's) is the robot's actuator limit: a
command above it is refused; changing it rebuilds nothing.

Ranges: the problem parameters have the planner's (the core's,
:mod:`og_planner.core.models.problem`): positions within +-1e6, covariance entries and
``measurement_noise`` / ``distance_noise_coeff`` at most 1e6 (``measurement_noise`` >= 1e-30),
at most 200 landmarks with unique ids in ``[0, 2**31 - 1]``; ``seed`` >= 0, every rate
(:data:`RATE_PARAMETERS`: ``rate_hz``, ``control_rate``, ``odom_rate``, ``range_rate``,
``bearing_rate``, ``clock_rate``) in ``(0, MAX_RATE_HZ]``, ``cmd_timeout`` in
``(0, MAX_CMD_TIMEOUT]`` s, ``real_time_factor`` in ``(0, MAX_REAL_TIME_FACTOR]``,
``odom_twist_noise`` two standard deviations in ``[0, MAX_TWIST_NOISE]``, ``frame_prefix`` at
most 256 characters without whitespace, frame ids non-empty and, with the prefix, at most 256
characters (the settings hold the prefixed names). The timed mode's values form a
:class:`~og_planner.core.execution.base_driver.DriverTiming` (:attr:`SimRobotSettings.timing`).
The closed ranges
(``measurement_noise``, ``distance_noise_coeff``, ``seed``, ``workspace_bound``) are also in
the descriptors, so rclpy refuses a value outside before the callbacks run. Error messages
quote at most a bounded prefix of a bad value
(:func:`og_planner.core.models.errors.format_value`).

The specs are the parameter layer's (:class:`og_planner.ros.parameters.ParameterSpec`); the
node declares them with :func:`og_planner.ros.parameters.declare_parameters`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Tuple

import numpy as np

from og_planner.ros import conversions
from og_planner.core.execution.base_driver import DriverTiming
from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ProblemError, format_value
from og_planner.ros.parameters import ParameterSpec
from og_planner.core.models.problem import (MAX_CONTROL_BOUND, MAX_NAME_LENGTH,
                                            PlanningProblem, check_name)
from og_planner.ros import problem_parameters
from og_planner.ros import field_values

__all__ = [
    'DEFAULT_ODOM_TWIST_NOISE',
    'DEFAULT_WORKSPACE_BOUND',
    'MODES',
    'NODE_PARAMETERS',
    'RATE_PARAMETERS',
    'RESET_PARAMETERS',
    'TIMING_PARAMETERS',
    'SCENARIO_PARAMETER',
    'SimRobotSettings',
    'WORKSPACE_BOUND_RANGE',
    'describe_problem',
    'parameter_specs',
    'settings_from_parameters',
]

#: Stepping modes: one step per command (deterministic) or on a timer.
MODES = ('lockstep', 'timed')

#: Default of ``workspace_bound`` [m]: ``reset_robot`` refuses ``|x|, |y|`` above it.
DEFAULT_WORKSPACE_BOUND = 1e3
#: Accepted range of ``workspace_bound`` [m].
WORKSPACE_BOUND_RANGE = (1e-3, 1e6)
#: Largest rate of the timed mode [Hz] (a timer period of at least 1 ms).
MAX_RATE_HZ = 1000.0
#: Default ``odom_twist_noise``: standard deviations of the odometry's twist [m/s, rad/s].
DEFAULT_ODOM_TWIST_NOISE = (0.01, 0.01)
#: Largest ``odom_twist_noise`` value.
MAX_TWIST_NOISE = 1e3
#: Largest ``real_time_factor``.
MAX_REAL_TIME_FACTOR = 100.0
#: Largest ``cmd_timeout`` [s].
MAX_CMD_TIMEOUT = 3600.0


#: The scenario that gives the problem defaults (read-only).
SCENARIO_PARAMETER = ParameterSpec(
    'scenario', 'string', 'paper_range_squared',
    'Problem the true system comes from (start-up only): a bundled scenario name or a '
    'problem-file path. It gives the defaults of the problem parameters.',
    'paper_range_squared, paper_range, paper_range_low_noise, or a YAML/JSON file',
    read_only=True)

#: ``name: (kind, description, constraints)`` of the true-system parameters; their
#: defaults are the scenario's values.
_SYSTEM_DOCS: Dict[str, Tuple[str, str, str]] = {
    'motion_model': ('string', 'Motion model of the true system; "" = the scenario\'s.',
                     '"single_integrator" or "unicycle"'),
    'time_step': ('double', 'Duration dt of one unicycle step [s]; 0 = the scenario\'s '
                  '(unused by the single integrator).', '0 or 0 < dt <= 1e6'),
    'observation_model': ('string', 'Observation model, one measurement per landmark (or a '
                          'range and a bearing of each: range_bearing); "" = the scenario\'s.',
                          '"range", "range_squared", "bearing" or "range_bearing"'),
    'start_mean': ('double_array', 'Mean of the initial true state x_0 (length n); [] = the '
                   'scenario\'s.', 'finite, |x_i| <= 1e6'),
    'initial_covariance': ('double_array', 'Covariance of x_0, n x n row-major; [] = the '
                           'scenario\'s.', 'symmetric positive semi-definite, |P_ij| <= 1e6'),
    'process_noise': ('double_array', 'Process-noise covariance Sigma_omega, n x n row-major; '
                      '[] = the scenario\'s.', 'symmetric positive semi-definite, |P_ij| <= 1e6'),
    'measurement_noise': ('double', 'Measurement-noise variance sigma_nu of each landmark '
                          'measurement.', '1e-30 <= sigma_nu <= 1e6'),
    'distance_noise_coeff': ('double', 'Distance-dependent noise c: variance sigma_nu + '
                             'c r_i^2 (0 = off).', '0 <= c <= 1e6'),
    'bearing_noise': ('double', 'Noise variance of the bearing rows of range_bearing [rad^2] '
                      '(0 = unused: the other models).',
                      'range_bearing: 1e-30 <= value <= 1e6; else 0 or in that range'),
    'landmark_ids': ('integer_array', 'Landmark ids, one per landmark; [] = the scenario\'s '
                     '(0..L-1 when landmark_positions has another count).',
                     'unique, 0 <= id <= 2^31 - 1'),
    'landmark_positions': ('double_array', 'Landmark positions in the map frame, flat x0, y0, '
                           'x1, y1, ... [m]; [] = the scenario\'s.',
                           'an even count, 1 to 200 points, |.| <= 1e6'),
    'landmark_covariances': ('double_array', 'Covariance of each landmark\'s true position, '
                             '2 x 2 row-major per landmark [m^2]; [] = the scenario\'s (known '
                             'exactly when landmark_positions has another count), zeros = '
                             'known exactly.', '4 per landmark, symmetric positive '
                             'semi-definite, |.| <= 1e6; isotropic (s I) for range_bearing'),
    'control_bound': ('double', 'Actuator limit r_u: a command with ||u||_2 above it (relative '
                      'tolerance COMMAND_BOUND_RTOL) is refused, not applied.',
                      '0 < r_u <= 1e6'),
}

#: Kinds of the obstacle parameters (:data:`og_planner.ros.problem_parameters.OBSTACLE_PARAMETERS`).
_OBSTACLE_KINDS = {'obstacle_discs': 'double_array', 'obstacle_walls': 'double_array',
                   'obstacle_polygon_sizes': 'integer_array',
                   'obstacle_polygon_vertices': 'double_array', 'robot_radius': 'double',
                   'collision_probability': 'double'}
# The obstacles, with the planner's names and meaning; their values are taken as given ([] =
# none), defaults the scenario's. A change does not reset the robot (the dynamics do not
# see the obstacles): only the collision report (/diagnostics) uses them.
_SYSTEM_DOCS.update({
    name: (_OBSTACLE_KINDS[name], description + ' The robot reports collisions '
           '(/diagnostics), it is not stopped.', constraints)
    for name, (description, constraints) in problem_parameters.OBSTACLE_PARAMETER_DOCS.items()})

#: Descriptor ranges of the scalar true-system parameters (the planner's).
_SYSTEM_RANGES = {**problem_parameters.SYSTEM_PARAMETER_RANGES,
                  **problem_parameters.OBSTACLE_PARAMETER_RANGES,
                  'control_bound': (0.0, MAX_CONTROL_BOUND)}

#: The robot's own parameters.
NODE_PARAMETERS = (
    ParameterSpec('seed', 'integer', 0,
                  'Seed of the random generator at start-up; a change reseeds and resets the '
                  'robot.', '>= 0', range=(0, 2**63 - 1)),
    ParameterSpec('mode', 'string', 'lockstep',
                  '"lockstep": one plan step per ControlCommand on cmd for the current step '
                  '(deterministic); "timed": a base driver, cmd_vel integrated at rate_hz.',
                  '"lockstep" or "timed"'),
    ParameterSpec('rate_hz', 'double', 50.0, 'Integration rate of the timed mode [Hz].',
                  f'0 < rate_hz <= {MAX_RATE_HZ:g}'),
    ParameterSpec('control_rate', 'double', 20.0,
                  'Step rate of the plan [Hz]: the single integrator\'s step lasts '
                  '1/control_rate s (cmd_vel u / step_duration); the unicycle\'s is its dt.',
                  f'0 < control_rate <= {MAX_RATE_HZ:g}'),
    ParameterSpec('cmd_vel_stamped', 'bool', True,
                  'Timed mode: cmd_vel is geometry_msgs/TwistStamped (true) or Twist (false). '
                  'Start-up only.', read_only=True),
    ParameterSpec('cmd_timeout', 'double', 0.5,
                  'Timed mode: the held cmd_vel is zeroed after this long without a valid '
                  'one [s] (the base driver\'s safety stop).', '0 < cmd_timeout <= 3600'),
    ParameterSpec('odom_rate', 'double', 50.0,
                  'Rate of odom and TF odom -> base_link in timed mode [Hz] (at most once per '
                  'integration step).', f'0 < odom_rate <= {MAX_RATE_HZ:g}'),
    ParameterSpec('range_rate', 'double', 10.0,
                  'Rate of the range / range_squared measurements in timed mode [Hz].',
                  f'0 < range_rate <= {MAX_RATE_HZ:g}'),
    ParameterSpec('bearing_rate', 'double', 5.0,
                  'Rate of the bearing measurements in timed mode [Hz].',
                  f'0 < bearing_rate <= {MAX_RATE_HZ:g}'),
    ParameterSpec('odom_twist_noise', 'double_array', list(DEFAULT_ODOM_TWIST_NOISE),
                  'Standard deviations of the wheel-odometry twist in timed mode: of v and '
                  'omega (unicycle) or of the two velocity components (single integrator) '
                  '[m/s, rad/s]; off with simulate_noise false.',
                  f'two values in [0, {MAX_TWIST_NOISE:g}]'),
    ParameterSpec('publish_clock', 'bool', False,
                  'Publish /clock (rosgraph_msgs/Clock) at clock_rate, advancing simulated '
                  'time at real_time_factor, and stamp everything with it. Start-up only.',
                  read_only=True),
    ParameterSpec('clock_rate', 'double', 100.0, 'Rate of /clock [Hz] (publish_clock).',
                  f'0 < clock_rate <= {MAX_RATE_HZ:g}'),
    ParameterSpec('real_time_factor', 'double', 1.0,
                  'Simulated seconds per wall-clock second (publish_clock).',
                  f'0 < real_time_factor <= {MAX_REAL_TIME_FACTOR:g}'),
    ParameterSpec('simulate_noise', 'bool', True,
                  'false: x_0 = start_mean, no process, measurement or odometry noise (the '
                  'published variances still are the model\'s).'),
    ParameterSpec('frame_prefix', 'string', '',
                  'Prepended to every frame id the robot publishes (e.g. "robot1/"), so that '
                  'robots in different namespaces do not collide on /tf.',
                  f'at most {MAX_NAME_LENGTH} characters, no whitespace'),
    ParameterSpec('frame_id', 'string', conversions.MAP_FRAME,
                  'Frame of the ground-truth pose (REP-105), after frame_prefix.',
                  f'non-empty, at most {MAX_NAME_LENGTH} characters'),
    ParameterSpec('odom_frame_id', 'string', 'odom',
                  'Frame of the wheel odometry (parent of sensor_frame_id on /tf), after '
                  'frame_prefix.', f'non-empty, at most {MAX_NAME_LENGTH} characters'),
    ParameterSpec('sensor_frame_id', 'string', conversions.SENSOR_FRAME,
                  'The robot\'s body frame: child of odom_frame_id, frame of the '
                  'measurements, after frame_prefix.',
                  f'non-empty, at most {MAX_NAME_LENGTH} characters'),
    ParameterSpec('workspace_bound', 'double', DEFAULT_WORKSPACE_BOUND,
                  'reset_robot refuses a state with |x| or |y| above this bound [m] (the '
                  'workspace; non-finite states are always refused).',
                  f'finite, in [{WORKSPACE_BOUND_RANGE[0]:g}, {WORKSPACE_BOUND_RANGE[1]:g}]',
                  range=WORKSPACE_BOUND_RANGE),
)

#: The rate parameters (Hz, in ``(0, MAX_RATE_HZ]``).
RATE_PARAMETERS = ('rate_hz', 'control_rate', 'odom_rate', 'range_rate', 'bearing_rate',
                   'clock_rate')
#: Parameters of the timed mode's driver (a change re-times it, :class:`DriverTiming`).
TIMING_PARAMETERS = ('rate_hz', 'control_rate', 'cmd_timeout', 'odom_rate', 'range_rate',
                     'bearing_rate', 'odom_twist_noise')

#: Parameters whose change rebuilds the true system and resets the robot (with ``seed``).
RESET_PARAMETERS = tuple(problem_parameters.SYSTEM_PARAMETERS) + ('seed',)


def parameter_specs(scenario: PlanningProblem) -> Tuple[ParameterSpec, ...]:
    """Every parameter of the node; the problem parameters default to ``scenario``'s values.

    Parameters
    ----------
    scenario : PlanningProblem
        The problem named by the ``scenario`` parameter.

    Returns
    -------
    tuple of ParameterSpec
        ``scenario`` first, then :data:`og_planner.ros.problem_parameters.SYSTEM_PARAMETERS`, then
        :data:`NODE_PARAMETERS`.
    """
    defaults = problem_parameters.problem_to_parameters(scenario)
    system = tuple(ParameterSpec(name, kind, defaults[name], description, constraints,
                                 range=_SYSTEM_RANGES.get(name))
                   for name, (kind, description, constraints) in _SYSTEM_DOCS.items())
    return (SCENARIO_PARAMETER,) + system + NODE_PARAMETERS


@dataclass(frozen=True)
class SimRobotSettings:
    """Validated node settings.

    Attributes
    ----------
    problem : PlanningProblem
        The true system (the scenario with the problem parameters applied).
    seed : int
        ``>= 0``.
    mode : str
        One of :data:`MODES`.
    rate_hz : float
        ``> 0``.
    simulate_noise : bool
    frame_id, sensor_frame_id, odom_frame_id : str
        Non-empty, with ``frame_prefix`` prepended (the published names).
    workspace_bound : float
        In :data:`WORKSPACE_BOUND_RANGE` [m].
    timing : DriverTiming
        The timed mode's rates, timeout and odometry noise (``rate_hz`` included).
    cmd_vel_stamped, publish_clock : bool
    clock_rate, real_time_factor : float
        ``> 0``.
    frame_prefix : str
    """

    problem: PlanningProblem
    seed: int
    mode: str
    rate_hz: float
    simulate_noise: bool
    frame_id: str
    sensor_frame_id: str
    workspace_bound: float = DEFAULT_WORKSPACE_BOUND
    timing: DriverTiming = DriverTiming()
    odom_frame_id: str = 'odom'
    cmd_vel_stamped: bool = True
    publish_clock: bool = False
    clock_rate: float = 100.0
    real_time_factor: float = 1.0
    frame_prefix: str = ''


def _is_empty(value: Any) -> bool:
    return not isinstance(value, (bool, int, float)) and len(value) == 0


def system_from_parameters(values: Mapping[str, Any], scenario: PlanningProblem
                           ) -> PlanningProblem:
    """Return the true system set by the problem parameters, validated.

    Parameters
    ----------
    values : mapping
        A value for each name of :data:`og_planner.ros.problem_parameters.SYSTEM_PARAMETERS`
        (empty array / string = ``scenario``'s).
    scenario : PlanningProblem
        Defaults, and the planner-only fields.

    Returns
    -------
    PlanningProblem
        Built and validated by :func:`og_planner.ros.problem_parameters.problem_from_parameters`,
        whose :class:`~og_planner.core.models.errors.ProblemError` names the parameter and its
        value.
    """
    defaults = problem_parameters.problem_to_parameters(scenario)
    params = {}
    for name in problem_parameters.SYSTEM_PARAMETERS:
        value = values[name]
        params[name] = defaults[name] if _is_empty(value) else value
    if _is_empty(values['landmark_ids']) and not _is_empty(values['landmark_positions']):
        count = len(values['landmark_positions']) // 2
        if count != len(defaults['landmark_ids']):
            params['landmark_ids'] = list(range(count))
    if _is_empty(values['landmark_covariances']) and not _is_empty(values['landmark_positions']):
        if len(values['landmark_positions']) != len(defaults['landmark_positions']):
            params['landmark_covariances'] = []  # other landmarks: known exactly
    # The robot has no goal or initial path: put the goal at the start (always reachable)
    # and use no initial path / weight, so that only the true system is validated.
    start = field_values.vector(params['start_mean'], 'start_mean')
    if start.size >= 2:
        params['goal'] = field_values.flat(start[:2])
    params['initial_path'] = []
    params['control_weight'] = []
    params['control_bound'] = values['control_bound']  # the actuator limit (no reset)
    for name in problem_parameters.OBSTACLE_PARAMETERS:  # as given: [] = none (no reset)
        params[name] = values[name]
    return problem_parameters.problem_from_parameters(params, base=scenario)


def _error(name: str, value: Any, reason: str) -> ProblemError:
    return ProblemError.for_field(name, value, reason)


def settings_from_parameters(values: Mapping[str, Any], scenario: PlanningProblem
                             ) -> SimRobotSettings:
    """Return validated settings from a complete ``{parameter name: value}`` mapping.

    Parameters
    ----------
    values : mapping
        A value for every parameter of :func:`parameter_specs` but ``scenario``.
    scenario : PlanningProblem
        The problem of the ``scenario`` parameter.

    Returns
    -------
    SimRobotSettings

    Raises
    ------
    ProblemError
        The message names the offending parameter and its value.
    """
    missing = [p.name for p in parameter_specs(scenario)[1:] if p.name not in values]
    if missing:
        raise ProblemError(f'{missing[0]}: missing parameter(s) {format_value(missing)}',
                           field=missing[0])
    seed = values['seed']
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise _error('seed', seed, 'must be an integer >= 0')
    mode = values['mode']
    if mode not in MODES:
        raise _error('mode', mode, f'must be one of {MODES}')
    rates = {name: _positive(values, name, MAX_RATE_HZ, 'a finite rate', '[Hz]')
             for name in RATE_PARAMETERS}
    cmd_timeout = _positive(values, 'cmd_timeout', MAX_CMD_TIMEOUT, 'a finite timeout', '[s]')
    real_time_factor = _positive(values, 'real_time_factor', MAX_REAL_TIME_FACTOR,
                                 'a finite factor', '')
    flags = {}
    for name in ('simulate_noise', 'cmd_vel_stamped', 'publish_clock'):
        if not isinstance(values[name], (bool, np.bool_)):
            raise _error(name, values[name], 'must be a boolean')
        flags[name] = bool(values[name])
    noise = values['odom_twist_noise']
    try:
        twist_noise = finite_vector('odom_twist_noise', noise, 2)
    except ProblemError as err:
        raise _error('odom_twist_noise', noise, str(err).split(': ', 1)[-1]) from None
    if np.any(twist_noise < 0) or np.any(twist_noise > MAX_TWIST_NOISE):
        raise _error('odom_twist_noise', noise,
                     f'standard deviations must be in [0, {MAX_TWIST_NOISE:g}]')
    prefix = check_name('frame_prefix', values['frame_prefix'])
    if any(c.isspace() for c in prefix):
        raise _error('frame_prefix', prefix, 'must not contain whitespace')
    frames = {name: prefix + check_name(name, values[name], allow_empty=False)
              for name in ('frame_id', 'sensor_frame_id', 'odom_frame_id')}
    for name, frame in frames.items():
        if len(frame) > MAX_NAME_LENGTH:
            raise _error(name, frame, f'with frame_prefix {len(frame)} characters; at most '
                         f'{MAX_NAME_LENGTH} allowed')
    bound = values['workspace_bound']
    lo, hi = WORKSPACE_BOUND_RANGE
    if isinstance(bound, bool) or not isinstance(bound, (int, float)) \
            or not math.isfinite(bound) or not lo <= bound <= hi:
        raise _error('workspace_bound', bound, f'must be a finite bound in [{lo:g}, {hi:g}] [m]')
    problem = system_from_parameters(values, scenario)
    timing = DriverTiming(rate_hz=rates['rate_hz'], control_rate=rates['control_rate'],
                          cmd_timeout=cmd_timeout, odom_rate=rates['odom_rate'],
                          range_rate=rates['range_rate'], bearing_rate=rates['bearing_rate'],
                          odom_twist_noise=tuple(float(v) for v in twist_noise))
    return SimRobotSettings(
        problem=problem,
        seed=int(seed),
        mode=mode,
        rate_hz=rates['rate_hz'],
        simulate_noise=flags['simulate_noise'],
        frame_id=frames['frame_id'],
        sensor_frame_id=frames['sensor_frame_id'],
        workspace_bound=float(bound),
        timing=timing,
        odom_frame_id=frames['odom_frame_id'],
        cmd_vel_stamped=flags['cmd_vel_stamped'],
        publish_clock=flags['publish_clock'],
        clock_rate=rates['clock_rate'],
        real_time_factor=real_time_factor,
        frame_prefix=prefix,
    )


def _positive(values: Mapping[str, Any], name: str, high: float, what: str,
              unit: str) -> float:
    """Return ``values[name]`` as a float in ``(0, high]``, else a ProblemError naming it."""
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not 0 < value <= high:
        raise _error(name, value, f'must be {what} > 0 and <= {high:g} {unit}'.rstrip())
    return float(value)


def describe_problem(problem: PlanningProblem) -> str:
    """One line naming the true system (for the log; arrays quoted as bounded prefixes)."""
    return (f'{problem.motion_model} / {problem.observation_model}, start_mean '
            f'{format_value(problem.start_mean)}, {len(problem.landmark_ids)} landmarks '
            f'{format_value(problem.landmark_ids)} at '
            f'{format_value(problem.landmarks)}, sigma_nu '
            f'{problem.measurement_noise:g}, distance coeff {problem.distance_coeff:g}'
            + (f', {len(problem.obstacles)} obstacles (robot radius {problem.robot_radius:g} m; '
               'collisions reported, not prevented)' if problem.obstacles else ''))
