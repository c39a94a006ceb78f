"""The one exception of :mod:`og_planner.bag`: :class:`BagError`, with what is wrong.

Every module of the package (interface library, QoS, writer, reader, recovery) raises it
for a bag that cannot be written or read and for a bad call, with ``kind`` saying which.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

__all__ = ['BagError']


class BagError(ValueError):
    """A bag that cannot be written or read, with the reason in the message.

    Attributes
    ----------
    kind:
        What is wrong: ``'missing'``, ``'empty'``, ``'unfinished'`` (storage file without
        ``metadata.yaml``), ``'truncated'``, ``'corrupt'``, ``'foreign'`` (not a rosbag2
        bag), ``'exists'`` (refusing to overwrite), ``'busy'`` (still being recorded: a
        live :class:`BagWriter` holds the lock on its storage file), ``'unrecoverable'``
        (an unfinished bag without one complete message), ``'type'`` (unknown message
        type) or ``'usage'`` (a bad call, e.g. an unknown topic).
    path:
        The bag (or file) concerned, when there is one.
    """

    def __init__(self, message: str, kind: str = 'usage', path: Optional[Path] = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.path = path
