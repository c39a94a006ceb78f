"""Reading rosbag2 bags back: :class:`BagReader`, :func:`read_messages`, the bag checks.

Reading is delegated to rosbags' :class:`rosbags.highlevel.AnyReader`, which decodes with
the definitions embedded in the bag. :class:`BagReader`, :func:`read_messages`,
:func:`messages_by_topic` and :func:`bag_info` yield deserialized messages per topic (the
objects of rosbags' typestore) and, first checking the bag (:func:`check_bag`), turn a
missing, empty, unfinished, truncated or foreign bag into a :class:`BagError` saying which.
:func:`to_builtin` makes plain data of a decoded (or an rclpy) message.
"""
from __future__ import annotations

import dataclasses
import os
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, List, Optional, Tuple

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import ReaderError
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from og_planner.bag.errors import BagError

__all__ = ['BagInfo', 'BagMessage', 'BagReader', 'RECOVERED_KEY', 'TopicInfo', 'bag_info',
           'check_bag', 'messages_by_topic', 'read_messages', 'storage_files', 'to_builtin']

#: ``custom_data`` key (``metadata.yaml``) of a bag rebuilt from an unfinished recording by
#: :mod:`og_planner.bag.recovery`; its value says from what and how many messages.
RECOVERED_KEY = 'og_planner.recovered'

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_SQLITE_MAGIC = b'SQLite format 3\x00'


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: name, type, message count and offered QoS profiles."""

    name: str
    msgtype: str
    count: int
    offered_qos: Tuple[Qos, ...] = ()
    type_hash: str = ''


@dataclass(frozen=True)
class BagInfo:
    """What ``ros2 bag info`` shows: storage, times, counts and topics."""

    path: Path
    storage_identifier: str
    ros_distro: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: Dict[str, TopicInfo] = field(default_factory=dict)
    #: ``metadata.yaml``'s ``custom_data`` (e.g. :data:`RECOVERED_KEY` of a repaired bag).
    custom_data: Dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, receive time [ns] and the decoded message.

    ``message`` is an object of rosbags' typestore (a dataclass with the ROS field
    names; arrays of numbers are numpy arrays); :func:`to_builtin` makes plain data of it.
    """

    topic: str
    msgtype: str
    timestamp: int
    message: Any


def storage_files(path: Path) -> List[Path]:
    """Return the storage files (``.mcap``, ``.db3``, compressed too) in bag directory ``path``."""
    return sorted(p for p in path.iterdir()
                  if p.is_file() and (p.suffix in ('.mcap', '.db3')
                                      or p.name.endswith(('.mcap.zstd', '.db3.zstd'))))


def _check_storage_file(bag: Path, storage: Path) -> None:
    """Recognize an empty, truncated or foreign storage file before rosbags reads it."""
    size = storage.stat().st_size
    if storage.suffix == '.mcap':
        with storage.open('rb') as handle:
            head = handle.read(8)
            if size >= 8:
                handle.seek(-8, os.SEEK_END)
            tail = handle.read(8)
        if size == 0:
            raise BagError(f'truncated bag {bag}: {storage.name} is empty (0 bytes)',
                           kind='truncated', path=bag)
        if head != _MCAP_MAGIC:
            raise BagError(f'not a rosbag2 bag: {storage.name} in {bag} is not an MCAP file '
                           '(bad magic)', kind='foreign', path=bag)
        if size < 2 * len(_MCAP_MAGIC) + 37 or tail != _MCAP_MAGIC:
            raise BagError(
                f'truncated bag {bag}: {storage.name} ends after {size} bytes without the '
                'MCAP footer (the file was cut off, copied partially or the recorder was '
                f'killed before closing); `og-bag-repair {bag}` recovers its complete '
                'chunks', kind='truncated', path=bag)
    elif storage.suffix == '.db3':
        with storage.open('rb') as handle:
            head = handle.read(100)  # the SQLite database header
        if size == 0:
            raise BagError(f'truncated bag {bag}: {storage.name} is empty (0 bytes)',
                           kind='truncated', path=bag)
        if not head.startswith(_SQLITE_MAGIC):
            raise BagError(f'not a rosbag2 bag: {storage.name} in {bag} is not an SQLite '
                           'database', kind='foreign', path=bag)
        page_size = int.from_bytes(head[16:18], 'big') if len(head) == 100 else 0
        page_size = 65536 if page_size == 1 else page_size
        pages = int.from_bytes(head[28:32], 'big') if len(head) == 100 else 0
        header_valid = head[24:28] == head[92:96]  # the page count is trustworthy
        wal = storage.with_name(storage.name + '-wal').exists()
        if len(head) < 100 or (header_valid and not wal and size < page_size * pages):
            raise BagError(
                f'truncated bag {bag}: {storage.name} has {size} bytes, its header announces '
                f'{page_size * pages} (the file was cut off or copied partially)',
                kind='truncated', path=bag)


def check_bag(path: Path) -> None:
    """Raise :class:`BagError` for what is plainly not a readable bag at ``path``.

    Checks, without rosbags, that ``path`` exists, is a bag directory with a
    ``metadata.yaml`` (else ``kind`` ``'unfinished'`` when a storage file is there) listing
    storage files that are present and neither empty, cut off nor foreign (an MCAP file
    needs its footer: else ``'truncated'``); a bare ``.mcap`` / ``.db3`` file is checked
    the same way. :meth:`BagReader.open` runs it first.

    Raises
    ------
    BagError
        With ``kind`` ``'missing'``, ``'empty'``, ``'unfinished'``, ``'foreign'``,
        ``'corrupt'`` or ``'truncated'``.
    """
    if not path.exists():
        raise BagError(f'no bag at {path}: the path does not exist', kind='missing', path=path)
    if path.is_file():
        if path.suffix in ('.mcap', '.db3'):
            _check_storage_file(path, path)
            return
        raise BagError(f'not a rosbag2 bag: {path} is a file, not a bag directory (nor an '
                       '.mcap / .db3 file)', kind='foreign', path=path)
    entries = sorted(p.name for p in path.iterdir())
    if not entries:
        raise BagError(f'empty bag directory {path}: no metadata.yaml and no storage file',
                       kind='empty', path=path)
    storages = storage_files(path)
    meta = path / 'metadata.yaml'
    if not meta.is_file():
        if storages:
            raise BagError(
                f'unfinished bag {path}: {", ".join(p.name for p in storages)} but no '
                'metadata.yaml (the recording was not closed: killed?); `og-bag-repair '
                f'{path}` rebuilds it', kind='unfinished', path=path)
        raise BagError(f'not a rosbag2 bag: {path} has no metadata.yaml (it contains '
                       f'{", ".join(entries[:5])}{", ..." if len(entries) > 5 else ""})',
                       kind='foreign', path=path)
    try:
        content = YAML(typ='safe').load(meta.read_text(encoding='utf-8'))
    except (YAMLError, UnicodeDecodeError) as err:
        raise BagError(f'not a rosbag2 bag: {meta} is not YAML ({type(err).__name__})',
                       kind='foreign', path=path) from None
    info = content.get('rosbag2_bagfile_information') if isinstance(content, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'not a rosbag2 bag: {meta} has no rosbag2_bagfile_information',
                       kind='foreign', path=path)
    files = info.get('relative_file_paths') or []
    if not isinstance(files, list):
        raise BagError(f'corrupt bag {path}: relative_file_paths is not a list',
                       kind='corrupt', path=path)
    missing = [str(f) for f in files if not (path / Path(str(f)).name).is_file()]
    if missing:
        raise BagError(f'truncated bag {path}: metadata.yaml lists {", ".join(missing)} '
                       'which is missing', kind='truncated', path=path)
    for name in files:
        _check_storage_file(path, path / Path(str(name)).name)


def _as_bag_error(path: Path, err: BaseException) -> BagError:
    text = str(err) or type(err).__name__
    lowered = text.lower()
    if any(w in lowered for w in ('magic', 'footer', 'truncat', 'unexpected end',
                                  'could not read', 'not enough')):
        kind, what = 'truncated', 'truncated bag'
    else:
        kind, what = 'corrupt', 'unreadable bag'
    return BagError(f'{what} {path}: {text}', kind=kind, path=path)


_READ_ERRORS = (AnyReaderError, ReaderError, TypesysError, KeyError, IndexError, EOFError,
                ValueError, AssertionError, OSError)


class BagReader:
    """Read a rosbag2 bag (any storage rosbags supports) with its embedded definitions.

    Parameters
    ----------
    path:
        Bag directory (or a bare ``.mcap`` / ``.db3`` file).

    Raises
    ------
    BagError
        From :meth:`open` (or entering the ``with`` block) when the bag is missing,
        empty, unfinished, truncated, corrupt or not a rosbag2 bag; and from
        :meth:`messages` when the data turns out to be damaged.
    """

    def __init__(self, path: os.PathLike) -> None:
        self.path = Path(path)
        self._reader: Optional[AnyReader] = None

    def open(self) -> 'BagReader':
        """Check and open the bag."""
        check_bag(self.path)
        try:
            reader = AnyReader([self.path])
            reader.open()
        except _READ_ERRORS as err:
            raise _as_bag_error(self.path, err) from None
        self._reader = reader
        return self

    def close(self) -> None:
        """Close the bag (idempotent)."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def __enter__(self) -> 'BagReader':
        """Open the bag (:meth:`open`) for a ``with`` block."""
        return self.open()

    def __exit__(self, *exc: object) -> None:
        """Close the bag (:meth:`close`)."""
        self.close()

    def _open_reader(self) -> AnyReader:
        if self._reader is None:
            raise BagError(f'bag {self.path} is not open')
        return self._reader

    @property
    def typestore(self) -> Typestore:
        """The types of the bag, built from its embedded definitions."""
        return self._open_reader().typestore

    @property
    def info(self) -> BagInfo:
        """Storage, distribution, times, counts and topics."""
        reader = self._open_reader()
        topics: Dict[str, TopicInfo] = {}
        for conn in reader.connections:
            qos = (tuple(conn.ext.offered_qos_profiles)
                   if isinstance(conn.ext, ConnectionExtRosbag2) else ())
            old = topics.get(conn.topic)
            topics[conn.topic] = TopicInfo(conn.topic, conn.msgtype,
                                           conn.msgcount + (old.count if old else 0),
                                           qos, conn.digest)
        identifier = {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(self.path.suffix, '')
        ros_distro = ''
        custom: Dict[str, str] = {}
        if self.path.is_dir():
            data = YAML(typ='safe').load((self.path / 'metadata.yaml').read_text('utf-8'))
            info = data['rosbag2_bagfile_information']
            identifier = str(info.get('storage_identifier', ''))
            ros_distro = str(info.get('ros_distro', '') or '')
            raw = info.get('custom_data')
            custom = {str(k): str(v) for k, v in raw.items()} if isinstance(raw, dict) else {}
        count = reader.message_count
        return BagInfo(self.path, identifier, ros_distro,
                       reader.start_time if count else 0, reader.end_time if count else 0,
                       count, topics, custom)

    @property
    def topics(self) -> Dict[str, TopicInfo]:
        """``{topic: TopicInfo}`` of every recorded topic."""
        return self.info.topics

    def raw_messages(self, topics: Optional[Iterable[str]] = None
                     ) -> Iterator[Tuple[str, str, int, bytes]]:
        """``(topic, msgtype, timestamp_ns, cdr_bytes)`` in time order.

        Parameters
        ----------
        topics:
            Only these topics (unknown names are ignored); default: all.
        """
        reader = self._open_reader()
        wanted = None if topics is None else set(topics)
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None and not connections:
            return
        try:
            for conn, timestamp, data in reader.messages(connections=connections):
                yield conn.topic, conn.msgtype, timestamp, data
        except _READ_ERRORS as err:
            raise _as_bag_error(self.path, err) from None

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[BagMessage]:
        """Yield decoded :class:`BagMessage` objects in time order (optionally of some topics)."""
        reader = self._open_reader()
        for topic, msgtype, timestamp, data in self.raw_messages(topics):
            try:
                message = reader.deserialize(data, msgtype)
            except _READ_ERRORS as err:
                raise BagError(f'corrupt bag {self.path}: a {msgtype} message on {topic} at '
                               f'{timestamp} ns does not decode: {err}', kind='corrupt',
                               path=self.path) from None
            yield BagMessage(topic, msgtype, timestamp, message)


def bag_info(path: os.PathLike) -> BagInfo:
    """Summary of the bag at ``path`` (raises :class:`BagError` if unreadable)."""
    with BagReader(path) as reader:
        return reader.info


def read_messages(path: os.PathLike, topics: Optional[Iterable[str]] = None
                  ) -> Iterator[BagMessage]:
    """Yield the decoded messages of the bag at ``path`` in time order.

    Parameters
    ----------
    path:
        Bag directory.
    topics:
        Only these (fully qualified) topics; default: all.

    Raises
    ------
    BagError
        When the bag is missing, empty, unfinished, truncated, corrupt or foreign.
    """
    with BagReader(path) as reader:
        yield from reader.messages(topics)


def messages_by_topic(path: os.PathLike, topics: Optional[Iterable[str]] = None
                      ) -> Dict[str, List[BagMessage]]:
    """``{topic: [BagMessage, ...]}`` (time order) for every recorded topic.

    Every recorded topic has an entry, possibly empty; see :func:`read_messages`.
    """
    with BagReader(path) as reader:
        wanted = None if topics is None else list(topics)
        out: Dict[str, List[BagMessage]] = {
            t: [] for t in reader.topics if wanted is None or t in wanted}
        for msg in reader.messages(wanted):
            out[msg.topic].append(msg)
    return out


def to_builtin(message: Any) -> Any:
    """Plain Python data (dicts, lists, numbers, strings) of a message.

    Works on rosbags' decoded messages and on rclpy message objects alike (duck-typed:
    no rclpy import), so a recorded message can be compared with the one published:
    ``to_builtin(bag_msg.message) == to_builtin(rclpy_msg)``. Numeric arrays become lists.
    """
    if isinstance(message, np.ndarray):
        return message.tolist()
    if isinstance(message, (array, list, tuple)):
        return [to_builtin(v) for v in message]
    if isinstance(message, np.generic):
        return message.item()
    if isinstance(message, (bytes, bytearray)):
        return list(message)
    if dataclasses.is_dataclass(message) and not isinstance(message, type):
        # rosbags' classes carry __msgtype__ and the constants as (ClassVar) fields.
        return {f.name: to_builtin(getattr(message, f.name))
                for f in dataclasses.fields(message)
                if not f.name.startswith('__') and 'ClassVar' not in str(f.type)}
    fields = getattr(type(message), 'get_fields_and_field_types', None)
    if callable(fields):  # an rclpy message: ``byte`` fields hold 1-byte bytes objects
        out = {}
        for name, kind in fields().items():
            value = getattr(message, name)
            if 'octet' in kind:
                value = (value[0] if isinstance(value, bytes) and kind == 'octet'
                         else [v[0] if isinstance(v, bytes) else v for v in value])
            out[name] = to_builtin(value)
        return out
    return message
