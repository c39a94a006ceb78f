"""The tracker node's parameters: defaults, descriptions, ranges and validators.

:data:`PARAMETER_SPECS` are the :class:`og_planner.ros.parameters.ParameterSpec` of the
``tracker`` node (:mod:`og_planner.tracker.node`): defaults :data:`DEFAULTS`, the accepted
time ranges :data:`RANGES`, and the one validator :func:`parameter_reason`, which says why
a value is refused (the filter parameters through
:func:`og_planner.tracker.goals.filter_parameter_reason`, the LQR weights by their
definiteness).

The parameters
--------------
``lqr_state_weight`` (double[], default ``[1.0]``), ``lqr_control_weight`` (double[], default
``[0.1]``): LQR weights ``W_x``, ``W_u`` as one value ``s`` (``s I``), a diagonal, or a
row-major matrix; ``W_x`` is also the terminal weight. (Not ``control_weight``: that name is
the planning problem's ``W^u``, shared by every node through the ``/**`` section of the
parameter file.) ``measurement_timeout`` (s, 2.0, in [0.01, 3600]), ``ready_timeout`` (s,
30.0, in [0.01, 3600]), ``retransmit_period`` (s, 0.02, in [0.005, 60]),
``mahalanobis_gate`` (true), ``gate_probability`` (0.999), ``reset_robot_on_execute``
(true), ``frame_id`` ("map"), ``diagnostics_period`` (s, 1.0, in [0.01, 3600]); the ranges
are :data:`RANGES`. Measurement screening (``gate_wait``,
``max_range``), replanning (``replan_mode`` none | every | deviation, ``replan_period``,
``replan_nis_window``, ``replan_nis_probability``, ``replan_sigma_bound``,
``replan_timeout``, ``replan_on_failure`` continue | abort, ``replan_max_iterations``,
``replan_time_limit``) and the verdict (``on_inconsistent`` abort | fail,
``max_gated_fraction``, ``max_inconsistent_fraction``, ``consistency_window``,
``consistency_probability``, ``nis_band``, ``goal_confidence``): docs/ARCHITECTURE.md,
section "The tracker: measurement choice, replanning, verdict". ``filter`` ("auto"): the
measurement update, built by the core (:class:`~og_planner.core.estimation.ekf.BeliefEKF`): ``auto``
executes a plan with the filter its trajectory names (``BeliefTrajectory.filter``: ``slr``
for a ``lin_aware`` plan; ``ekf`` when it names none), or ``ekf``, ``iekf`` (iterated EKF),
``slr`` (statistically linearized), ``gsf`` (Gaussian sum) or ``pf`` (particle filter, seed 0;
both lockstep only: docs/MULTIMODAL.md); ``iekf_max_iterations`` (20, an integer in [1, 1000])
and ``iekf_tolerance`` (1e-10, in [1e-15, 1e6]) configure ``iekf`` (both bound the work of
every update: :data:`og_planner.tracker.goals.IEKF_RANGES`). ``step_time_budget`` (s, 5.0,
in [0.01, 3600]): the computation a step may take (the control, the filter update, the
replan trigger; the waits for the measurement and a replan's answer have their own
timeouts) before the execution aborts, naming the step. The filter that ran is the
result's ``filter``, named in its message and in /diagnostics (``filter``). Numbers may be
given as integers.

Timed mode (issue 17; :mod:`og_planner.tracker.timed`): ``execution_mode`` (auto | lockstep
| timed; auto follows the robot's ``robot_info.mode``), ``control_rate`` (Hz, 20.0),
``motion_input`` (commands | odometry), ``history_length`` (s, 1.0), ``cmd_vel_stamped``
(true: TwistStamped, false: Twist). The continuous outputs
(:mod:`og_planner.tracker.publishing`): ``publish_rate`` (Hz, 30.0) and ``frame_prefix``
(""), read at start-up.

``replan_mode``'s old spelling ``off`` is accepted for one release as ``none``, with a
deprecation warning the node logs (:func:`deprecated_replan_mode`,
:func:`current_replan_mode`); so is the boolean false that YAML 1.1 makes of it
(``-p replan_mode:=off``, ``ros2 param set /tracker replan_mode off``, ``replan_mode: off``
in a parameter file): ``replan_mode`` is dynamically typed for that.
"""
from __future__ import annotations

import math
from functools import partial
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
from rclpy.parameter import Parameter

from og_planner.core.estimation.filters import DEFAULT_IEKF_MAX_ITERATIONS, DEFAULT_IEKF_TOLERANCE
from og_planner.ros.field_values import renamed_error
from og_planner.core.models.errors import ProblemError, format_value
from og_planner.core.execution.replan_policy import DEPRECATED_REPLAN_MODES, ReplanPolicy
from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.ros.parameters import ParameterSpec
from og_planner.tracker.goals import (AUTO_FILTER, IEKF_RANGES, MAX_IEKF_ITERATIONS,
                                      MIN_IEKF_TOLERANCE, filter_parameter_reason)

__all__ = ['CHOICES', 'DEFAULTS', 'NUMBER_RANGES', 'RANGES', 'PARAMETER_SPECS',
           'REPLAN_FIELDS', 'current_replan_mode', 'deprecated_replan_mode', 'parameter_reason',
           'replan_policy']

#: Default parameter values (described in the module docstring).
DEFAULTS: Dict[str, Any] = {
    'lqr_state_weight': list(DEFAULT_LQR_STATE_WEIGHT),
    'lqr_control_weight': list(DEFAULT_LQR_CONTROL_WEIGHT),
    'measurement_timeout': 2.0,
    'ready_timeout': 30.0,
    'retransmit_period': 0.02,
    'mahalanobis_gate': True,
    'gate_probability': 0.999,
    'gate_wait': 0.1,
    'max_range': 100.0,
    'max_gated_fraction': 0.5,
    'max_inconsistent_fraction': 0.1,
    'consistency_window': 10,
    'consistency_probability': 0.99,
    'nis_band': 'upper',
    'goal_confidence': 0.99,
    'on_inconsistent': 'abort',
    'replan_mode': 'none',
    'replan_period': 10,
    'replan_nis_window': 5,
    'replan_nis_probability': 0.99,
    'replan_sigma_bound': 3.0,
    'replan_timeout': 5.0,
    'replan_on_failure': 'continue',
    'replan_max_iterations': 0,
    'replan_time_limit': 0.0,
    'reset_robot_on_execute': True,
    'frame_id': 'map',
    'diagnostics_period': 1.0,
    'filter': AUTO_FILTER,
    'iekf_max_iterations': DEFAULT_IEKF_MAX_ITERATIONS,
    'iekf_tolerance': DEFAULT_IEKF_TOLERANCE,
    'step_time_budget': 5.0,
    # timed mode and the continuous outputs (tracker/timed.py, tracker/publishing.py)
    'execution_mode': 'auto',
    'control_rate': 20.0,
    'motion_input': 'commands',
    'history_length': 1.0,
    'publish_rate': 30.0,
    'cmd_vel_stamped': True,
    'frame_prefix': '',
}

_DESCRIPTIONS = {
    'lqr_state_weight': 'LQR state weight W_x (also terminal): [s] = s*I, n values = diagonal, '
                    'n*n values = row-major matrix; symmetric PSD',
    'lqr_control_weight': 'LQR control weight W_u: [s] = s*I, m values = diagonal, m*m values = '
                      'row-major matrix; symmetric positive definite',
    'measurement_timeout': 'seconds to wait for a valid measurement of a step (and for the '
                           'reset_robot service) before the execution aborts; in '
                           '[0.01, 3600]',
    'ready_timeout': 'seconds to wait, before the first step, for matched cmd/range '
                     'endpoints and the robot\'s ready robot_info; in [0.01, 3600]',
    'retransmit_period': 'seconds between retransmissions of an unanswered command; in '
                         '[0.005, 60]',
    'mahalanobis_gate': 'reject measurements whose NIS exceeds chi2.ppf(gate_probability, dim) '
                        '(dim = landmarks measured; 16.27 for 3 landmarks at 0.999)',
    'gate_probability': 'chi-square probability of the Mahalanobis gate (and of the NIS '
                        'warning in /diagnostics); in (0, 1); 0.999: threshold 16.27 for 3 '
                        'landmarks',
    'gate_wait': 'seconds to keep waiting, after a measurement of a step failed the gate, for '
                 'one that passes (then the gated one is used: a predict-only step; a second '
                 'gated one ends the wait); in [0, 60]',
    'max_range': 'largest physically possible range [m]: a range above it (range_squared '
                 'above 0.5 max_range^2) is rejected before the filter; in [1e-9, 1e9]',
    'max_gated_fraction': 'an execution with more than this fraction of its steps gated '
                          '(predict-only) fails; in [0, 1]',
    'max_inconsistent_fraction': 'an execution with more than this fraction of its NIS '
                                 'windows outside their band fails; in [0, 1]',
    'consistency_window': 'steps of the sliding NIS window of the execution verdict; an '
                          'integer in [1, 100000]',
    'consistency_probability': 'two-sided chi-square band probability of the NIS window; in '
                               '(0, 1)',
    'nis_band': 'which NIS window sums are inconsistent: "upper" (above the band: the '
                'filter is overconfident) or "both" (outside the two-sided band; a '
                'noise-free robot, NIS = 0, then fails every execution)',
    'goal_confidence': 'confidence with which the final estimate must be inside the goal '
                       'ball; in (0, 1)',
    'on_inconsistent': 'an execution whose verdict fails: "abort" (the goal is aborted with '
                       'the reasons) or "fail" (the goal succeeds with success = false and '
                       'the reasons)',
    'replan_mode': 'replanning from the live belief: "none", "every" (every replan_period '
                   'steps) or "deviation" (NIS window outside its band, or the estimate '
                   'beyond replan_sigma_bound sigma of the plan); "off" (or false) is the '
                   'deprecated spelling of "none"',
    'replan_period': 'steps between replans of replan_mode "every"; an integer in [1, 100000]',
    'replan_nis_window': 'updates in the NIS window of replan_mode "deviation"; an integer in '
                         '[1, 100000]',
    'replan_nis_probability': 'two-sided chi-square band probability of that window; in '
                              '(0, 1)',
    'replan_sigma_bound': 'Mahalanobis distance of x_hat - x_plan under the planned P beyond '
                          'which replan_mode "deviation" replans; in [1e-9, 1e9]',
    'replan_timeout': 'seconds to wait for the planner\'s answer to a replan; in [0.01, 3600]',
    'replan_on_failure': 'a replan that fails or is not answered within replan_timeout: '
                         '"continue" (on the old plan, counted and reported) or "abort"',
    'replan_max_iterations': 'solver iterations of a replan (Plan.max_iterations; 0: the '
                             'planner\'s default); an integer in [0, 100000]',
    'replan_time_limit': 'solver time limit of a replan [s] (Plan.time_limit; 0: the '
                         'planner\'s default); in [0, 3600]',
    'reset_robot_on_execute': 'call reset_robot (state empty, seed -1) before each execution',
    'frame_id': 'frame of the published estimates (REP-105 map frame)',
    'diagnostics_period': 'seconds between /diagnostics messages; in [0.01, 3600]',
    'filter': 'measurement update of the execution: "auto" (the filter the plan\'s '
              'trajectory names, "ekf" when it names none), "ekf", "iekf" (iterated EKF), '
              '"slr" (statistically linearized, the lin_aware plan\'s model), "gsf" '
              '(Gaussian sum) or "pf" (particle filter; both lockstep only)',
    'iekf_max_iterations': 'iteration cap of the iterated EKF (filter iekf); an integer in '
                           f'[1, {MAX_IEKF_ITERATIONS}]',
    'iekf_tolerance': 'stop tolerance ||x_{i+1} - x_i|| of the iterated EKF (filter iekf); '
                      f'in [{MIN_IEKF_TOLERANCE:g}, {IEKF_RANGES["iekf_tolerance"][1]:g}]',
    'step_time_budget': 'seconds of computation a step may take (the control, the filter '
                        'update and the replan trigger; the waits for the measurement and '
                        'for a replan\'s answer have their own timeouts): a step beyond it '
                        'aborts the execution, naming the step; in [0.01, 3600]',
    'execution_mode': 'how an execution talks to the robot: "lockstep" (ControlCommand on '
                      'cmd, one RangeMeasurement per step), "timed" (cmd_vel at control_rate, '
                      'measurements fused by their stamps) or "auto" (the robot_info mode)',
    'control_rate': 'timed mode: controls per second [Hz] (the single integrator\'s step '
                    'duration is 1 / control_rate; a unicycle plan\'s dt must equal it); in '
                    '[0.1, 1000]',
    'motion_input': 'timed mode: the motion input of the prediction, "commands" (the '
                    'commanded controls) or "odometry" (the twist on odom, its covariance '
                    'added through B)',
    'history_length': 'timed mode: seconds of filter history; a measurement older than the '
                      'last fused one but within it is fused by rewinding and replaying, an '
                      'older one is refused and counted; in [0, 60]',
    'publish_rate': 'rate [Hz] of odometry/filtered and TF map -> odom (also when idle); '
                    'read at start-up; in [0.1, 1000]',
    'cmd_vel_stamped': 'timed mode: cmd_vel is geometry_msgs/TwistStamped (true) or '
                       'geometry_msgs/Twist (false); read at start-up',
    'frame_prefix': 'prepended to every frame id the tracker publishes (map, odom, base_link '
                    'and frame_id); read at start-up',
}

#: Accepted ranges ``(floor, cap)`` [s] of the time parameters (both ends included): the
#: floors keep a misconfigured node from flooding the graph (1e-6 s diagnostics or 1e-9 s
#: retransmissions would publish thousands of messages per second).
RANGES: Dict[str, Tuple[float, float]] = {
    'measurement_timeout': (0.01, 3600.0),
    'ready_timeout': (0.01, 3600.0),
    'retransmit_period': (0.005, 60.0),
    'diagnostics_period': (0.01, 3600.0),
    'step_time_budget': (0.01, 3600.0),
}

#: Floor of the positive lengths and bounds (``max_range``, ``replan_sigma_bound``): a
#: value such as 5e-324 is degenerate (every range rejected, a replan at every step).
MIN_POSITIVE = 1e-9

#: Ranges ``(low, high, low_open, high_open)`` of the other numeric parameters.
NUMBER_RANGES: Dict[str, Tuple[float, float, bool, bool]] = {
    'gate_probability': (0.0, 1.0, True, True),
    'gate_wait': (0.0, 60.0, False, False),
    'max_range': (MIN_POSITIVE, 1e9, False, False),
    'max_gated_fraction': (0.0, 1.0, False, False),
    'max_inconsistent_fraction': (0.0, 1.0, False, False),
    'consistency_window': (1, 100000, False, False),
    'consistency_probability': (0.0, 1.0, True, True),
    'goal_confidence': (0.0, 1.0, True, True),
    'replan_period': (1, 100000, False, False),
    'replan_nis_window': (1, 100000, False, False),
    'replan_nis_probability': (0.0, 1.0, True, True),
    'replan_sigma_bound': (MIN_POSITIVE, 1e9, False, False),
    'replan_timeout': (0.01, 3600.0, False, False),
    'replan_max_iterations': (0, 100000, False, False),
    'replan_time_limit': (0.0, 3600.0, False, False),
    'control_rate': (0.1, 1000.0, False, False),
    'history_length': (0.0, 60.0, False, False),
    'publish_rate': (0.1, 1000.0, False, False),
}
#: Accepted values of the string choices.
CHOICES: Dict[str, Tuple[str, ...]] = {
    'on_inconsistent': ('abort', 'fail'),
    'nis_band': ('upper', 'both'),
    'replan_mode': ('none', 'every', 'deviation'),
    'replan_on_failure': ('continue', 'abort'),
    'execution_mode': ('auto', 'lockstep', 'timed'),
    'motion_input': ('commands', 'odometry'),
}
_INTEGER_PARAMS = ('consistency_window', 'replan_period', 'replan_nis_window',
                   'replan_max_iterations')
_DOUBLE_PARAMS = ('measurement_timeout', 'ready_timeout', 'retransmit_period',
                  'diagnostics_period', 'step_time_budget') + tuple(n for n in NUMBER_RANGES
                                                if n not in _INTEGER_PARAMS)
_WEIGHT_PARAMS = ('lqr_state_weight', 'lqr_control_weight')
_FILTER_PARAMS = ('filter', 'iekf_max_iterations', 'iekf_tolerance')


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _weight_reason(name: str, value: Any) -> Optional[str]:
    """Why a weight parameter value is refused (``None`` when valid)."""
    if not isinstance(value, (list, tuple)) and not hasattr(value, 'tolist'):
        return f'{name}: need a list of numbers, got {format_value(value)}'
    values = list(value.tolist() if hasattr(value, 'tolist') else value)
    if not values or not all(_is_number(v) for v in values):
        return f'{name}: need a non-empty list of numbers, got {format_value(values)}'
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        return f'{name}: values must be finite, got {format_value(values)}'
    strict = name == 'lqr_control_weight'
    ok_diag = bool(np.all(arr > 0.0) if strict else np.all(arr >= 0.0))
    k = int(round(math.sqrt(arr.size)))
    ok_full = False
    if k > 1 and k * k == arr.size:
        mat = arr.reshape(k, k)
        if np.allclose(mat, mat.T, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(mat).max()))):
            lam = float(np.linalg.eigvalsh(0.5 * (mat + mat.T))[0])
            ok_full = lam > 0.0 if strict else lam >= -1e-12
    if ok_diag or ok_full:
        return None
    kind = 'positive definite' if strict else 'positive semi-definite'
    return (f'{name} = {format_value(values)}: must be {kind}: one value s (s*I) or a '
            f'diagonal with every value {">" if strict else ">="} 0, or a symmetric {kind} '
            'row-major matrix')


def _range_reason(name: str, value: Any) -> Optional[str]:
    """Why a number is outside :data:`NUMBER_RANGES` of ``name`` (``None``: inside)."""
    lo, hi, lo_open, hi_open = NUMBER_RANGES[name]
    v = float(value)
    if (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi):
        return None
    return (f'{name} = {format_value(value)}: must be in {"(" if lo_open else "["}{lo:g}, '
            f'{hi:g}{")" if hi_open else "]"}')


def parameter_reason(name: str, value: Any) -> Optional[str]:
    """Why ``value`` is refused for the tracker parameter ``name`` (``None`` when valid)."""
    if name in _WEIGHT_PARAMS:
        return _weight_reason(name, value)
    if name in _DOUBLE_PARAMS:
        if not _is_number(value) or not math.isfinite(float(value)):
            return f'{name}: need a finite number, got {format_value(value)}'
        if name in NUMBER_RANGES:
            return _range_reason(name, value)
        lo, hi = RANGES[name]
        if not lo <= float(value) <= hi:
            return f'{name} = {format_value(value)}: must be in [{lo:g}, {hi:g}] [s]'
        return None
    if name in _INTEGER_PARAMS:
        if isinstance(value, bool) or not isinstance(value, int):
            return f'{name}: need an integer, got {format_value(value)}'
        return _range_reason(name, value)
    if name in CHOICES:
        if name == 'replan_mode' and deprecated_replan_mode(value) is not None:
            return None
        if value not in CHOICES[name]:
            return (f'{name} = {format_value(value)}: must be one of '
                    f'{", ".join(CHOICES[name])}')
        return None
    if name in ('mahalanobis_gate', 'reset_robot_on_execute', 'cmd_vel_stamped'):
        return (None if isinstance(value, bool)
                else f'{name}: need a boolean, got {format_value(value)}')
    if name == 'frame_id':
        if not isinstance(value, str) or not value.strip():
            return f'frame_id: need a non-empty string, got {format_value(value)}'
        return None
    if name == 'frame_prefix':
        if not isinstance(value, str) or any(c.isspace() for c in value):
            return f'frame_prefix: need a string without spaces, got {format_value(value)}'
        return None
    if name in _FILTER_PARAMS:
        return filter_parameter_reason(name, value)
    return None


def replan_policy(values: Dict[str, Any]) -> ReplanPolicy:
    """Return the core's :class:`~.replan_policy.ReplanPolicy` of the parameters.

    ``replan_mode``, ``replan_period``, ``replan_nis_window``, ``replan_nis_probability``,
    ``replan_sigma_bound`` and ``replan_on_failure`` (the policy's ``mode``, ``period``,
    ``nis_window``, ``nis_probability``, ``sigma_bound``, ``on_failure``); a deprecated
    ``replan_mode`` (:func:`deprecated_replan_mode`) is its mode.

    Raises
    ------
    ProblemError
        Naming the parameter.
    """
    kwargs = {fld: values[name] for name, fld in REPLAN_FIELDS.items()}
    kwargs['mode'] = deprecated_replan_mode(kwargs['mode']) or kwargs['mode']
    try:
        return ReplanPolicy(**kwargs)
    except ProblemError as exc:
        raise renamed_error(exc, REPLAN_FIELDS_INVERSE) from None


def deprecated_replan_mode(value: Any) -> Optional[str]:
    """Return the mode a deprecated ``replan_mode`` value stands for (``None``: not one).

    The old spelling ``"off"`` (the core's
    :data:`~og_planner.core.execution.replan_policy.DEPRECATED_REPLAN_MODES`) and the
    boolean ``False`` that YAML 1.1 reads ``off`` as stand for ``"none"``.
    """
    if value is False:
        return 'none'
    return DEPRECATED_REPLAN_MODES.get(value) if isinstance(value, str) else None


def current_replan_mode(parameters: List[Parameter], warn: Callable[[str], Any]
                        ) -> List[Parameter]:
    """Pre-set step of the tracker: a deprecated ``replan_mode`` becomes its mode.

    Each replaced value is reported through ``warn`` (the node's logger), naming the
    parameter, the value given and the spelling to use.
    """
    out = []
    for param in parameters:
        mode = deprecated_replan_mode(param.value) if param.name == 'replan_mode' else None
        if mode is not None:
            given = ("false (YAML 1.1 reads off as a boolean)" if param.value is False
                     else format_value(param.value))
            warn(f'replan_mode {given} is deprecated: taken as {mode!r}; set replan_mode '
                 f'to {mode!r}')
            param = Parameter('replan_mode', Parameter.Type.STRING, mode)
        out.append(param)
    return out


#: Tracker parameter -> field of :class:`~og_planner.core.execution.replan_policy.ReplanPolicy`.
REPLAN_FIELDS = {'replan_mode': 'mode', 'replan_period': 'period',
                 'replan_nis_window': 'nis_window',
                 'replan_nis_probability': 'nis_probability',
                 'replan_sigma_bound': 'sigma_bound', 'replan_on_failure': 'on_failure'}
REPLAN_FIELDS_INVERSE = {fld: name for name, fld in REPLAN_FIELDS.items()}


def _kind(name: str) -> str:
    if name in _WEIGHT_PARAMS:
        return 'double_array'
    if name in _DOUBLE_PARAMS or name == 'iekf_tolerance':
        return 'double'
    if name == 'iekf_max_iterations' or name in _INTEGER_PARAMS:
        return 'integer'
    return 'bool' if isinstance(DEFAULTS[name], bool) else 'string'


def _descriptor_range(name: str) -> Optional[Tuple[float, float]]:
    """Return the range of ``name`` for its descriptor (``None``: the parameter has none).

    Every numeric parameter has one, so ``ros2 param describe`` shows it and rclpy refuses
    a value outside it (naming the parameter, the range and the value) before the
    validators run. A descriptor range is closed: an open end (``gate_probability`` in
    ``(0, 1)``) is the closed end there, and :func:`parameter_reason` refuses the end value
    itself (the descriptor's ``additional_constraints`` says the range is open).
    """
    if name in NUMBER_RANGES:
        return NUMBER_RANGES[name][:2]
    if name in RANGES:
        return RANGES[name]
    return IEKF_RANGES.get(name)


def _constraints(name: str) -> str:
    """Return the descriptor's ``additional_constraints`` of ``name``: its exact range."""
    if name in NUMBER_RANGES:
        lo, hi, lo_open, hi_open = NUMBER_RANGES[name]
        return f'in {"(" if lo_open else "["}{lo:g}, {hi:g}{")" if hi_open else "]"}'
    if name in RANGES:
        return 'in [{:g}, {:g}] [s]'.format(*RANGES[name])
    if name in IEKF_RANGES:
        return 'in [{:g}, {:g}]'.format(*IEKF_RANGES[name])
    if name in CHOICES:
        return 'one of ' + ', '.join(CHOICES[name])
    return ''


#: The tracker's parameters (numbers and weights dynamically typed: the validators check
#: them, with the wording of :func:`parameter_reason`; every number has its descriptor
#: range, :func:`_descriptor_range`).
PARAMETER_SPECS: Tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(name, _kind(name), default, _DESCRIPTIONS[name], _constraints(name),
                  validate=partial(parameter_reason, name),
                  range=_descriptor_range(name),
                  # replan_mode: its deprecated false (`-p replan_mode:=off`) must get through
                  dynamic_typing=name in _DOUBLE_PARAMS or name in _WEIGHT_PARAMS
                  or name in ('iekf_tolerance', 'replan_mode'))
    for name, default in DEFAULTS.items())
