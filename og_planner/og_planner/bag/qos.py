"""Offered QoS profiles as rosbag2 stores them (``metadata.yaml``, MCAP channel metadata).

:func:`qos_profile` builds a :class:`rosbags.interfaces.Qos` from rmw policy names or
values; :data:`INFINITE` is the infinite duration the way rmw reports it.
"""
from __future__ import annotations

from typing import Optional, Union

from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)

from og_planner.bag.errors import BagError

__all__ = ['INFINITE', 'Policy', 'qos_profile']

#: An infinite QoS duration the way rmw reports it and rosbag2 stores it.
INFINITE = QosTime(9223372036, 854775807)

Policy = Union[str, int]


def qos_profile(reliability: Policy = 'reliable', durability: Policy = 'volatile', *,
                history: Policy = 'unknown', depth: int = 0,
                deadline_ns: Optional[int] = None, lifespan_ns: Optional[int] = None,
                liveliness: Policy = 'automatic',
                liveliness_lease_duration_ns: Optional[int] = None,
                avoid_ros_namespace_conventions: bool = False) -> Qos:
    """Build an offered QoS profile as rosbag2 stores it (``metadata.yaml``, MCAP channel).

    Parameters
    ----------
    reliability, durability, history, liveliness:
        Policies by their rmw names, case-insensitive (``'best_effort'``,
        ``'transient_local'``, ``'keep_last'``, ``'unknown'``, ...) or rmw integer values.
    depth:
        History depth.
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns:
        Durations [ns]; ``None`` (or rmw's maximum) is infinite.
    avoid_ros_namespace_conventions:
        As in rmw.

    Returns
    -------
    rosbags.interfaces.Qos

    Raises
    ------
    BagError
        For an unknown policy name or value.

    Notes
    -----
    The defaults are what discovery reports for a publisher: history ``unknown`` and
    depth 0 (DDS does not propagate them), infinite durations, automatic liveliness.
    """
    def enum(cls, value):
        try:
            return cls[value.upper()] if isinstance(value, str) else cls(int(value))
        except (KeyError, ValueError, TypeError):
            raise BagError(f'unknown QoS {cls.__name__} {value!r}') from None

    def duration(ns: Optional[int]) -> QosTime:
        if ns is None or ns >= 9223372036854775807:
            return INFINITE
        return QosTime(int(ns) // 1_000_000_000, int(ns) % 1_000_000_000)

    return Qos(enum(QosHistory, history), int(depth), enum(QosReliability, reliability),
               enum(QosDurability, durability), duration(deadline_ns), duration(lifespan_ns),
               enum(QosLiveliness, liveliness), duration(liveliness_lease_duration_ns),
               bool(avoid_ros_namespace_conventions))
