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
at most 200 landmarks with unique ids in ``[0, 2**31 - 1]``; ``seed`` >= 0, ``rate_hz`` in
``(0, MAX_RATE_HZ]``, frame ids non-empty and at most 256 characters. The closed ranges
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
from og_planner.core.models.errors import ProblemError, format_value
from og_planner.ros.parameters import ParameterSpec
from og_planner.core.models.problem import (MAX_CONTROL_BOUND, MAX_NAME_LENGTH,
                                            PlanningProblem, check_name)
from og_planner.ros import problem_parameters
from og_planner.ros import field_values

__all__ = [
    'DEFAULT_WORKSPACE_BOUND',
    'MODES',
    'NODE_PARAMETERS',
    'RESET_PARAMETERS',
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
#: Largest step rate of the timed mode [Hz] (a timer period of at least 1 ms).
MAX_RATE_HZ = 1000.0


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

#: Descriptor ranges of the scalar true-system parameters (the planner's).
_SYSTEM_RANGES = {**problem_parameters.SYSTEM_PARAMETER_RANGES,
                  'control_bound': (0.0, MAX_CONTROL_BOUND)}

#: The robot's own parameters.
NODE_PARAMETERS = (
    ParameterSpec('seed', 'integer', 0,
                  'Seed of the random generator at start-up; a change reseeds and resets the '
                  'robot.', '>= 0', range=(0, 2**63 - 1)),
    ParameterSpec('mode', 'string', 'lockstep',
                  '"lockstep": one step per control command of the current step '
                  '(deterministic); "timed": a step every 1/rate_hz s with the last command.',
                  '"lockstep" or "timed"'),
    ParameterSpec('rate_hz', 'double', 10.0, 'Step rate of the timed mode [Hz].',
                  f'0 < rate_hz <= {MAX_RATE_HZ:g}'),
    ParameterSpec('simulate_noise', 'bool', True,
                  'false: x_0 = start_mean, no process or measurement noise (the published '
                  'variances still are the model\'s).'),
    ParameterSpec('frame_id', 'string', conversions.MAP_FRAME,
                  'Frame of the ground-truth pose (REP-105).',
                  f'non-empty, at most {MAX_NAME_LENGTH} characters'),
    ParameterSpec('sensor_frame_id', 'string', conversions.SENSOR_FRAME,
                  'Frame in the header of the range measurements.',
                  f'non-empty, at most {MAX_NAME_LENGTH} characters'),
    ParameterSpec('workspace_bound', 'double', DEFAULT_WORKSPACE_BOUND,
                  'reset_robot refuses a state with |x| or |y| above this bound [m] (the '
                  'workspace; non-finite states are always refused).',
                  f'finite, in [{WORKSPACE_BOUND_RANGE[0]:g}, {WORKSPACE_BOUND_RANGE[1]:g}]',
                  range=WORKSPACE_BOUND_RANGE),
)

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
    frame_id, sensor_frame_id : str
        Non-empty.
    workspace_bound : float
        In :data:`WORKSPACE_BOUND_RANGE` [m].
    """

    problem: PlanningProblem
    seed: int
    mode: str
    rate_hz: float
    simulate_noise: bool
    frame_id: str
    sensor_frame_id: str
    workspace_bound: float = DEFAULT_WORKSPACE_BOUND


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
    rate_hz = values['rate_hz']
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) \
            or not math.isfinite(rate_hz) or not 0 < rate_hz <= MAX_RATE_HZ:
        raise _error('rate_hz', rate_hz, f'must be a finite rate > 0 and <= {MAX_RATE_HZ:g} [Hz]')
    simulate_noise = values['simulate_noise']
    if not isinstance(simulate_noise, (bool, np.bool_)):
        raise _error('simulate_noise', simulate_noise, 'must be a boolean')
    frames = {name: check_name(name, values[name], allow_empty=False)
              for name in ('frame_id', 'sensor_frame_id')}
    bound = values['workspace_bound']
    lo, hi = WORKSPACE_BOUND_RANGE
    if isinstance(bound, bool) or not isinstance(bound, (int, float)) \
            or not math.isfinite(bound) or not lo <= bound <= hi:
        raise _error('workspace_bound', bound, f'must be a finite bound in [{lo:g}, {hi:g}] [m]')
    return SimRobotSettings(
        problem=system_from_parameters(values, scenario),
        seed=int(seed),
        mode=mode,
        rate_hz=float(rate_hz),
        simulate_noise=bool(simulate_noise),
        frame_id=frames['frame_id'],
        sensor_frame_id=frames['sensor_frame_id'],
        workspace_bound=float(bound),
    )


def describe_problem(problem: PlanningProblem) -> str:
    """One line naming the true system (for the log; arrays quoted as bounded prefixes)."""
    return (f'{problem.motion_model} / {problem.observation_model}, start_mean '
            f'{format_value(problem.start_mean)}, {len(problem.landmark_ids)} landmarks '
            f'{format_value(problem.landmark_ids)} at '
            f'{format_value(problem.landmarks)}, sigma_nu '
            f'{problem.measurement_noise:g}, distance coeff {problem.distance_coeff:g}')
