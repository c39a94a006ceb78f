"""Input checks shared by the core and the nodes: finite numeric arrays.

Every core entry point that takes a vector or matrix from the outside (a problem file, a
ROS message, a parameter, a caller's array) turns it into a float array with
:func:`finite_array` or :func:`finite_vector`, so a bad value always gives the same kind of
:class:`~og_planner.core.models.errors.ProblemError`: one that names the field, says what was
expected and shows the value.

No rclpy import here (numpy only).
"""

from __future__ import annotations

from typing import Any, Optional, Tuple, Type

import numpy as np

from og_planner.core.models.errors import ProblemError

__all__ = ["as_float_array", "finite_array", "finite_vector", "positive_definite"]


def as_float_array(name: str, value: Any, error: Type[ProblemError] = ProblemError) -> np.ndarray:
    """``np.asarray(value, dtype=float)``, or a :class:`ProblemError` naming ``name``.

    Parameters
    ----------
    name : str
        Field name for the message.
    value : array_like
    error : type, optional
        The :class:`ProblemError` subclass raised (default :class:`ProblemError`).

    Returns
    -------
    ndarray of float

    Raises
    ------
    ProblemError
        ``value`` is not numeric (or ragged).
    """
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error.for_field(name, value, "not a numeric array") from None


def finite_array(name: str, value: Any, shape: Optional[Tuple[int, ...]] = None,
                 what: str = "", error: Type[ProblemError] = ProblemError) -> np.ndarray:
    """Return ``value`` as a finite float array of an optional exact shape.

    Parameters
    ----------
    name : str
        Field name for the message.
    value : array_like
    shape : tuple of int, optional
        Required shape (default: any).
    what : str, optional
        What the shape belongs to, for the message (e.g. ``"for unicycle"``).
    error : type, optional
        The :class:`ProblemError` subclass raised (default :class:`ProblemError`).

    Returns
    -------
    ndarray of float
        A new array when ``value`` was not already a float array.

    Raises
    ------
    ProblemError
        Not numeric, another shape, or a NaN/inf entry.
    """
    arr = as_float_array(name, value, error)
    if shape is not None and arr.shape != tuple(shape):
        raise error.for_field(
            name, value,
            f"shape {arr.shape}, expected {tuple(shape)}" + (f" {what}" if what else ""))
    if not np.all(np.isfinite(arr)):
        raise error.for_field(name, value, "must be finite (found NaN or inf)")
    return arr


def finite_vector(name: str, value: Any, length: Optional[int] = None, what: str = "",
                  error: Type[ProblemError] = ProblemError) -> np.ndarray:
    """Return ``value`` as a finite flat float vector (``reshape(-1)``) of an optional length.

    Parameters
    ----------
    name : str
        Field name for the message.
    value : array_like
    length : int, optional
        Required number of values (default: any).
    what : str, optional
        What the length belongs to, for the message (e.g. ``"for unicycle"``).
    error : type, optional
        The :class:`ProblemError` subclass raised (default :class:`ProblemError`).

    Returns
    -------
    ndarray of float, shape (length,)

    Raises
    ------
    ProblemError
        Not numeric, another length, or a NaN/inf entry.
    """
    arr = as_float_array(name, value, error).reshape(-1)
    if length is not None and arr.size != length:
        raise error.for_field(
            name, value, f"expected {length} values" + (f" {what}" if what else "")
            + f", got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise error.for_field(name, value, "must be finite (found NaN or inf)")
    return arr


def positive_definite(A: np.ndarray) -> np.ndarray:
    """Per matrix of a stack: does its Cholesky factorization exist? shape ``(N,)``."""
    try:
        np.linalg.cholesky(A)
        return np.ones(A.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        pass
    out = np.zeros(A.shape[0], dtype=bool)
    for r in range(A.shape[0]):  # rare: find the failing runs
        try:
            np.linalg.cholesky(A[r])
            out[r] = True
        except np.linalg.LinAlgError:
            pass
    return out
