"""Parameter-callback helper shared by the nodes: refuse a change with the reason.

A node's ``add_on_set_parameters_callback`` builds the would-be settings from the proposed
values; :func:`refuse_unless_valid` turns a :class:`~og_planner.core.errors.ProblemError`
from that into ``SetParametersResult(successful=False, reason=...)`` (and a warning), so a
bad ``ros2 param set`` is refused with its reason and never crashes the node.
"""
from __future__ import annotations

from typing import Callable, Sequence

from rcl_interfaces.msg import SetParametersResult

from og_planner.core.errors import ProblemError


def refuse_unless_valid(logger, parameters: Sequence, validate: Callable[[], object]
                        ) -> SetParametersResult:
    """Run ``validate()``; a ``ProblemError`` refuses the change with its text."""
    try:
        validate()
    except ProblemError as err:
        names = ', '.join(p.name for p in parameters)
        logger.warning(f'refused parameter change ({names}): {err}')
        return SetParametersResult(successful=False, reason=str(err))
    return SetParametersResult(successful=True)
