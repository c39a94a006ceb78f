"""Exceptions raised by the planning core.

Every rejection of user input is a :class:`ProblemError` (a :class:`ValueError`)
whose message names the offending field and its value, e.g.::

    ProblemError: control_bound = -0.8: must be > 0 (paper Problem 2/3, r_u > 0)

The only other error the core raises on purpose is
:class:`ObservationSingularityError`, a :class:`ProblemError` raised when a
range or bearing Jacobian is requested at a state that sits on a landmark
(``r = 0`` in the paper's ``H_t = (x_t / r_t, y_t / r_t)``, Section III-A),
where the Jacobian is undefined.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

__all__ = ["ProblemError", "ObservationSingularityError", "format_value", "shorten",
           "MAX_MESSAGE_CHARS"]

#: Longest text :func:`shorten` lets through by default (log lines, response messages).
MAX_MESSAGE_CHARS = 1000


def shorten(text: str, max_chars: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` on one line, cut to at most ``max_chars`` characters (ending ``...``).

    For log lines and response messages built from text that may quote user input
    (an exception's message, a reason): they stay bounded whatever the input's size.

    Parameters
    ----------
    text : str
    max_chars : int, optional
        Default :data:`MAX_MESSAGE_CHARS`.

    Returns
    -------
    str
    """
    text = " ".join(str(text).split())
    if len(text) > max_chars:
        text = text[: max_chars - 3] + "..."
    return text


def format_value(value: Any, max_chars: int = 120) -> str:
    """Render ``value`` compactly for an error message.

    Parameters
    ----------
    value : Any
        Scalar, sequence or array.
    max_chars : int, optional
        Longer renderings are cut and end with ``...``.

    Returns
    -------
    str
        A single-line rendering.
    """
    try:
        if isinstance(value, np.generic):
            text = repr(value.item())
        elif isinstance(value, (str, bytes)):
            # Only the prefix is rendered: a huge string costs no more than a short one.
            text = repr(value[: max_chars + 1])
        elif isinstance(value, np.ndarray) or (
            isinstance(value, (list, tuple)) and len(value) > 0
        ):
            arr = np.asarray(value)
            if arr.dtype.kind in "fiub":
                text = _render_array(arr)
            else:
                text = repr(value)
        else:
            text = repr(value)
    except Exception:  # pragma: no cover - repr of exotic objects
        text = object.__repr__(value)
    return shorten(text, max_chars)


def _render_array(arr: np.ndarray, edge: int = 3, small: int = 20) -> str:
    """Python-list rendering; more than ``small`` values: the first and last ``edge``."""
    if arr.size <= small:
        return repr(arr.tolist())
    flat = arr.reshape(-1)
    head = ", ".join(repr(v) for v in flat[:edge].tolist())
    tail = ", ".join(repr(v) for v in flat[-edge:].tolist())
    return f"[{head}, ..., {tail}] (shape {arr.shape})"


class ProblemError(ValueError):
    """Invalid planning-problem input.

    Parameters
    ----------
    message : str
        Complete human-readable message.  Use :meth:`for_field` to build the
        standard ``"<field> = <value>: <reason>"`` form.
    field : str, optional
        Name of the offending field (e.g. ``"initial_covariance"``).
    value : Any, optional
        The offending value.
    """

    def __init__(self, message: str, *, field: Optional[str] = None, value: Any = None):
        super().__init__(message)
        self.field = field
        self.value = value

    @classmethod
    def for_field(cls, field: str, value: Any, reason: str) -> "ProblemError":
        """Build ``"<field> = <value>: <reason>"``.

        Parameters
        ----------
        field : str
            Field name.
        value : Any
            Offending value (rendered with :func:`format_value`).
        reason : str
            What is wrong and what is expected.

        Returns
        -------
        ProblemError
        """
        return cls(f"{field} = {format_value(value)}: {reason}", field=field, value=value)


class ObservationSingularityError(ProblemError):
    """The state sits on a landmark (``r < 1e-9``): range/bearing Jacobian (or bearing) undefined.

    Parameters
    ----------
    landmark_id : int
        Identifier of the landmark.
    state : array_like
        The state at which the Jacobian was requested.
    kind : str
        Observation kind (``"range"`` or ``"bearing"``).
    distance : float
        The distance ``r`` found.
    what : str, optional
        What is undefined there: ``"Jacobian"`` (default, the estimator's and planner's
        linearization) or ``"measurement"`` (the bearing itself, for the sensor).
    """

    def __init__(self, landmark_id: int, state: Any, kind: str, distance: float,
                 what: str = "Jacobian"):
        state_txt = format_value(np.asarray(state, dtype=float))
        super().__init__(
            f"state = {state_txt}: lies on landmark {landmark_id} (r = {distance:.3g} < 1e-9); "
            f"the {kind} {what} is undefined there",
            field="state",
            value=state,
        )
        self.landmark_id = int(landmark_id)
        self.state = np.asarray(state, dtype=float)
        self.kind = kind
        self.distance = float(distance)
