"""The tracker node's parameters: defaults, descriptions, ranges and validators.

:data:`PARAMETER_SPECS` are the :class:`og_planner.parameters.ParameterSpec` of the
``tracker`` node (:mod:`og_planner.tracker_node`, whose module docstring describes each
parameter): defaults :data:`DEFAULTS`, the accepted time ranges :data:`RANGES`, and the
one validator :func:`parameter_reason`, which says why a value is refused (the filter
parameters through :func:`og_planner.tracker_goals.filter_parameter_reason`, the LQR weights
by their definiteness). The names are re-exported by :mod:`og_planner.tracker_node`.
"""
from __future__ import annotations

import math
from functools import partial
from typing import Any, Dict, Optional, Tuple

import numpy as np

from og_planner.core.ekf import DEFAULT_IEKF_MAX_ITERATIONS, DEFAULT_IEKF_TOLERANCE
from og_planner.core.errors import format_value
from og_planner.core.lqg import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.parameters import ParameterSpec
from og_planner.tracker_goals import AUTO_FILTER, filter_parameter_reason

__all__ = ['DEFAULTS', 'RANGES', 'PARAMETER_SPECS', 'parameter_reason']

#: Default parameter values (see the docstring of :mod:`og_planner.tracker_node`).
DEFAULTS: Dict[str, Any] = {
    'lqr_state_weight': list(DEFAULT_LQR_STATE_WEIGHT),
    'lqr_control_weight': list(DEFAULT_LQR_CONTROL_WEIGHT),
    'measurement_timeout': 2.0,
    'ready_timeout': 30.0,
    'retransmit_period': 0.02,
    'mahalanobis_gate': False,
    'gate_probability': 0.99,
    'reset_robot_on_execute': True,
    'frame_id': 'map',
    'diagnostics_period': 1.0,
    'filter': AUTO_FILTER,
    'iekf_max_iterations': DEFAULT_IEKF_MAX_ITERATIONS,
    'iekf_tolerance': DEFAULT_IEKF_TOLERANCE,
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
    'mahalanobis_gate': 'reject measurements whose NIS exceeds chi2.ppf(gate_probability, dim)',
    'gate_probability': 'chi-square probability of the Mahalanobis gate (and of the NIS '
                        'warning in /diagnostics); in (0, 1)',
    'reset_robot_on_execute': 'call reset_robot (state empty, seed -1) before each execution',
    'frame_id': 'frame of the published estimates (REP-105 map frame)',
    'diagnostics_period': 'seconds between /diagnostics messages; in [0.01, 3600]',
    'filter': 'measurement update of the execution: "auto" (the filter the plan\'s '
              'trajectory names, "ekf" when it names none), "ekf", "iekf" (iterated EKF) or '
              '"slr" (statistically linearized, the lin_aware plan\'s model)',
    'iekf_max_iterations': 'iteration cap of the iterated EKF (filter iekf); an integer >= 1',
    'iekf_tolerance': 'stop tolerance ||x_{i+1} - x_i|| of the iterated EKF (filter iekf); '
                      'finite and > 0',
}

#: Accepted ranges ``(floor, cap)`` [s] of the time parameters (both ends included): the
#: floors keep a misconfigured node from flooding the graph (1e-6 s diagnostics or 1e-9 s
#: retransmissions would publish thousands of messages per second).
RANGES: Dict[str, Tuple[float, float]] = {
    'measurement_timeout': (0.01, 3600.0),
    'ready_timeout': (0.01, 3600.0),
    'retransmit_period': (0.005, 60.0),
    'diagnostics_period': (0.01, 3600.0),
}

_DOUBLE_PARAMS = ('measurement_timeout', 'ready_timeout', 'retransmit_period',
                  'gate_probability', 'diagnostics_period')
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


def parameter_reason(name: str, value: Any) -> Optional[str]:
    """Why ``value`` is refused for the tracker parameter ``name`` (``None`` when valid)."""
    if name in _WEIGHT_PARAMS:
        return _weight_reason(name, value)
    if name in _DOUBLE_PARAMS:
        if not _is_number(value) or not math.isfinite(float(value)):
            return f'{name}: need a finite number, got {format_value(value)}'
        if name == 'gate_probability':
            if not 0.0 < float(value) < 1.0:
                return f'gate_probability = {format_value(value)}: must be in (0, 1)'
            return None
        lo, hi = RANGES[name]
        if not lo <= float(value) <= hi:
            return f'{name} = {format_value(value)}: must be in [{lo:g}, {hi:g}] [s]'
        return None
    if name in ('mahalanobis_gate', 'reset_robot_on_execute'):
        return (None if isinstance(value, bool)
                else f'{name}: need a boolean, got {format_value(value)}')
    if name == 'frame_id':
        if not isinstance(value, str) or not value.strip():
            return f'frame_id: need a non-empty string, got {format_value(value)}'
        return None
    if name in _FILTER_PARAMS:
        return filter_parameter_reason(name, value)
    return None


def _kind(name: str) -> str:
    if name in _WEIGHT_PARAMS:
        return 'double_array'
    if name in _DOUBLE_PARAMS or name == 'iekf_tolerance':
        return 'double'
    if name == 'iekf_max_iterations':
        return 'integer'
    return 'bool' if isinstance(DEFAULTS[name], bool) else 'string'


#: The tracker's parameters (numbers and weights dynamically typed: the validators check
#: them, with the wording of :func:`parameter_reason`).
PARAMETER_SPECS: Tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(name, _kind(name), default, _DESCRIPTIONS[name],
                  validate=partial(parameter_reason, name),
                  dynamic_typing=name in _DOUBLE_PARAMS or name in _WEIGHT_PARAMS
                  or name == 'iekf_tolerance')
    for name, default in DEFAULTS.items())
