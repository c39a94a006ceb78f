"""Every message of a bag, read without writing into it: :func:`read_bag`.

:func:`read_bag` reads every message of a bag (:class:`BagContents`) and never writes into
it: an unfinished MCAP recording (a killed recorder: no ``metadata.yaml`` or no MCAP
footer) is repaired into a temporary copy (:func:`og_planner.bag.recovery.recover_bag`
with an ``output``), read from there and the copy deleted — the bag stays as it was —
unless the caller asks for the repair in place (``repair='in_place'``: what
``og-bag-repair <bag>`` does, the original moved to ``<bag>.unfinished``) or for none
(``repair='never'``: an unfinished bag is a :class:`~og_planner.bag.errors.BagError`).
The read stage of ``og-report`` (:mod:`og_planner.report.bag_reader`); it imports the bag
package only (no planning core), so a file that is no bag is refused before anything heavy
is imported.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from og_planner.bag.reader import RECOVERED_KEY, bag_info, messages_by_topic
from og_planner.bag.recovery import needs_recovery, recover_bag

__all__ = ['BagContents', 'REPAIR_MODES', 'read_bag']

#: What :func:`read_bag` does with an unfinished recording: ``copy`` (repair a temporary
#: copy, the bag untouched), ``in_place`` (repair the bag itself, as ``og-bag-repair``),
#: ``never`` (refuse it).
REPAIR_MODES: Tuple[str, ...] = ('copy', 'in_place', 'never')


@dataclass(frozen=True)
class BagContents:
    """Every message of a bag, by topic, and what reading it took.

    Attributes
    ----------
    path : Path
        The bag as given (not the temporary copy a repair was read from).
    by_topic : dict
        ``{topic: [BagMessage, ...]}`` in time order; every recorded topic has an entry.
    notes : list of str
        Notes for the report: the bag was unfinished and repaired (now or earlier).
    """

    path: Path
    by_topic: Dict[str, List[Any]]
    notes: List[str] = field(default_factory=list)

    def topic(self, name: str) -> Optional[str]:
        """Return the recorded topic of a relative name (``/name`` first, else ``/<ns>/name``)."""
        topics = sorted(self.by_topic)
        if '/' + name in topics:
            return '/' + name
        matches = [t for t in topics if t.endswith('/' + name)]
        return matches[0] if matches else None

    def messages(self, name: str) -> List[Any]:
        """Return the messages of a relative topic name (:meth:`topic`; none: ``[]``)."""
        topic = self.topic(name)
        return self.by_topic[topic] if topic is not None else []


def _read_finished(bag: Path, read_from: Path, notes: List[str]) -> BagContents:
    """Read the finished bag ``read_from`` (``bag`` itself or its repaired copy)."""
    custom = bag_info(read_from).custom_data
    if not notes and RECOVERED_KEY in custom:
        notes = [f'unfinished bag, repaired earlier: {custom[RECOVERED_KEY]}']
    return BagContents(bag, messages_by_topic(read_from), notes)


def read_bag(path: os.PathLike, repair: str = 'copy',
             scratch: Optional[os.PathLike] = None) -> BagContents:
    """Read every message of the bag at ``path``; never write into it unless asked to.

    Parameters
    ----------
    path : path-like
        The bag directory (or a bare ``.mcap`` / ``.db3`` file).
    repair : str, optional
        One of :data:`REPAIR_MODES`, for an unfinished MCAP recording: ``copy`` (default)
        rebuilds a finished copy in a temporary directory under ``scratch``, reads it and
        deletes it, the bag untouched; ``in_place`` repairs the bag itself first (the
        original moved to ``<bag>.unfinished``); ``never`` refuses it. A finished bag is
        read as it is in every mode.
    scratch : path-like, optional
        Parent of the temporary copy (default: the system's temporary directory).

    Returns
    -------
    BagContents
        With a note when the bag was unfinished (what was recovered, and from where) or
        was repaired earlier (its ``custom_data``).

    Raises
    ------
    og_planner.bag.errors.BagError
        Missing, empty, corrupt or foreign bag; an unfinished one with nothing to recover
        (or any unfinished one with ``repair='never'``). Nothing is written then.
    ValueError
        ``repair`` is not one of :data:`REPAIR_MODES`.
    """
    if repair not in REPAIR_MODES:
        raise ValueError(f'repair must be one of {REPAIR_MODES}, got {repair!r}')
    bag = Path(path)
    if repair == 'never' or not needs_recovery(bag):  # the reader says what is wrong
        return _read_finished(bag, bag, [])
    if repair == 'in_place':
        return _read_finished(bag, bag, [recover_bag(bag).summary()])
    with tempfile.TemporaryDirectory(prefix='og-report-', dir=scratch) as tmp:
        copy = Path(tmp) / bag.name
        result = recover_bag(bag, copy)
        note = result.summary(f'the report reads a repaired copy, {bag} is left as it is '
                              f'(`og-bag-repair {bag}` repairs it)')
        return _read_finished(bag, copy, [note])
