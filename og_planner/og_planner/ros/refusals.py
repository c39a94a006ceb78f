"""What a node refused, for its ``/diagnostics``: counts per kind and the last reason.

Every node of the graph refuses bad input without changing its state — a parameter value
(the on-set-parameters callback), a plan request, an execute goal, a ``reset_robot``
state — and answers with the reason. :class:`RefusalLog` keeps the same facts for the
node's ``/diagnostics`` status, so that an operator watching ``ros2 topic echo
/diagnostics`` sees refusals that some other client caused: a counter per kind
(``refused parameters``, ``refused requests`` ...) and the last reason, cut to
:data:`MAX_REASON_CHARS` characters (a refused 10⁶-element array must not become a
megabyte of diagnostics).

No rclpy import: nodes turn :meth:`RefusalLog.values` into ``KeyValue`` pairs.
"""
from __future__ import annotations

import threading
import time
from typing import Dict, Optional, Tuple

from og_planner.core.models.errors import shorten

#: Longest reason kept (characters); longer ones end with ``...``.
MAX_REASON_CHARS = 300


class RefusalLog:
    """Thread-safe counts of refused inputs per kind, and the last refusal.

    Parameters
    ----------
    kinds : tuple of str
        The kinds reported even while their count is 0 (e.g. ``('parameters',
        'requests')``); other kinds are added when first recorded.
    """

    def __init__(self, kinds: Tuple[str, ...] = ()) -> None:
        self._lock = threading.Lock()
        self._counts: Dict[str, int] = {kind: 0 for kind in kinds}
        self._last: Optional[Tuple[str, str, float]] = None

    def record(self, kind: str, reason: str) -> None:
        """Count one refusal of ``kind`` (e.g. ``'parameters'``) with its reason."""
        text = shorten(str(reason), MAX_REASON_CHARS)
        with self._lock:
            self._counts[kind] = self._counts.get(kind, 0) + 1
            self._last = (kind, text, time.time())

    def count(self, kind: Optional[str] = None) -> int:
        """Refusals of ``kind`` so far (of every kind when ``None``)."""
        with self._lock:
            if kind is None:
                return sum(self._counts.values())
            return self._counts.get(kind, 0)

    @property
    def last(self) -> str:
        """``'<kind>: <reason>'`` of the latest refusal, ``''`` before any."""
        with self._lock:
            return '' if self._last is None else f'{self._last[0]}: {self._last[1]}'

    def values(self) -> Dict[str, str]:
        """Diagnostic key/values: ``refused <kind>`` counts and ``last refusal``."""
        with self._lock:
            out = {f'refused {kind}': str(n) for kind, n in self._counts.items()}
            out['last refusal'] = '' if self._last is None else f'{self._last[0]}: {self._last[1]}'
        return out
