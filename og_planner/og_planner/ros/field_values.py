"""Flat message and parameter values as checked arrays; core errors under user-facing names.

Shared by :mod:`og_planner.ros.conversions` (messages) and :mod:`og_planner.ros.problem_parameters`
(ROS parameters): a flat ``float64[]`` becomes a finite vector or row-major matrix, the
unicycle's ``motion_params['dt']`` is the ``time_step`` of both, and a
:class:`~og_planner.core.models.errors.ProblemError` of a core field is renamed to the field of the
message or parameter that carried it. No rclpy import here.
"""
from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ProblemError, format_value
from og_planner.core.models.problem import PlanningProblem


def vector(values: Sequence[float], field: str, length: Optional[int] = None) -> np.ndarray:
    """Return a finite float vector from a message array; ``ProblemError`` names ``field``."""
    return finite_vector(field, values, length)


def matrix(values: Sequence[float], field: str, rows: int,
           cols: Optional[int] = None) -> np.ndarray:
    """Return a finite ``rows x cols`` matrix from a row-major message array."""
    cols = rows if cols is None else cols
    arr = vector(values, field)
    if arr.size != rows * cols:
        raise ProblemError(
            f'{field}: expected {rows}x{cols} = {rows * cols} row-major values, got {arr.size}',
            field=field, value=arr)
    return arr.reshape(rows, cols)


def square_matrix(values: Sequence[float], field: str) -> np.ndarray:
    """Return a finite square matrix whose size follows from the number of values."""
    arr = vector(values, field)
    n = int(round(np.sqrt(arr.size)))
    if n * n != arr.size or n == 0:
        raise ProblemError(f'{field}: {arr.size} values {format_value(arr)} do not form a '
                           'square matrix (n x n, row-major)', field=field, value=arr)
    return arr.reshape(n, n)


def flat(array: np.ndarray) -> list:
    """Row-major list of floats for a message array."""
    return [float(v) for v in np.asarray(array, dtype=float).reshape(-1)]


def renamed_error(err: ProblemError, names: Mapping[str, str]) -> ProblemError:
    """``err`` with its field renamed through ``names`` (core field -> user-facing name).

    A message of the form ``"<field> = <value>: <reason>"`` becomes
    ``"<name> = <value>: <reason>"``; any other message gets a ``"<name>: "`` prefix.
    An indexed field ``"<base>[i]"`` (one landmark's covariance) takes the name of
    ``<base>`` with the index in its ``[]`` (``problem.landmarks[].covariance`` ->
    ``problem.landmarks[i].covariance``), or appended. Errors of unknown or already
    user-facing fields are returned unchanged.
    """
    field = getattr(err, 'field', None)
    name = names.get(field) if field else None
    if name is None and field and field.endswith(']') and '[' in field:
        base, index = field[:-1].split('[', 1)
        template = names.get(base)
        if template:
            name = (template.replace('[]', f'[{index}]', 1) if '[]' in template
                    else f'{template}[{index}]')
    if not name or name == field:
        return err
    text = str(err)
    text = name + text[len(field):] if text.startswith(field + ' ') else f'{name}: {text}'
    renamed = ProblemError(text, field=name, value=getattr(err, 'value', None))
    return renamed


def validate_renamed(problem: PlanningProblem, names: Mapping[str, str]) -> PlanningProblem:
    """``problem.validate()``, its error renamed through ``names`` (:func:`renamed_error`)."""
    try:
        return problem.validate()
    except ProblemError as err:
        raise renamed_error(err, names) from None


def time_step_of(problem: PlanningProblem) -> float:
    """Return the time step of a problem (``PlanningProblem.time_step``, parameter ``time_step``).

    The unicycle's ``motion_params['dt']`` [s]; 0 when the problem sets none (the model's
    default) and for the single integrator, which has no time step.
    """
    if problem.motion_model != 'unicycle':
        return 0.0
    return float((problem.motion_params or {}).get('dt', 0.0))


def motion_params_with_time_step(motion_model: str, base: Optional[Mapping[str, Any]],
                                 time_step: float) -> Dict[str, Any]:
    """Return the ``motion_params`` of ``motion_model`` with the time step ``time_step``.

    The unicycle: ``base``'s parameters with ``dt = time_step`` (``time_step`` 0: ``base``'s
    ``dt``, or the model's default when it has none). Other models have no time step: the
    ``dt`` of ``base`` (a unicycle's) is dropped and ``time_step`` is ignored. The value is
    checked by the motion model (finite and > 0).
    """
    params = dict(base or {})
    if motion_model == 'unicycle':
        if time_step != 0.0:
            params['dt'] = float(time_step)
    else:
        params.pop('dt', None)
    return params
