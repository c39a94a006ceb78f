"""Recording runs as rosbag2 bags (MCAP storage) and reading them back, without rclpy.

A bag here has the layout ``ros2 bag record`` writes on Jazzy: a directory with a
``metadata.yaml`` (rosbag2 format version 9) and one storage file — MCAP by default,
sqlite3 on request — holding CDR-serialized messages, the offered QoS profiles of each
topic, the RIHS01 type hash and the full message definition of every type, so that
``ros2 bag info`` / ``ros2 bag play`` on a ROS 2 install and third-party readers (rosbags,
``mcap``) read it without our packages (known differences: see the end of this text).
Writing and reading are delegated to the maintained ``rosbags`` library
(:class:`rosbags.rosbag2.Writer`, :class:`rosbags.highlevel.AnyReader`); this module adds
what it lacks for this project:

* :class:`InterfaceLibrary` finds the ``.msg`` and ``.action`` files of any package on
  the ament index (``AMENT_PREFIX_PATH``; the source tree as a fallback for
  ``og_interfaces_msgs``), derives the implicit types of actions (``Execute_Goal``,
  ``Execute_Result``, ``Execute_Feedback``, ``Execute_FeedbackMessage``) and builds each
  type's full definition the way rosbag2 does — the original text with its comments, then
  every dependency after a ``MSG:`` separator line.
* :func:`project_typestore` is the Jazzy typestore with our types registered.
* :class:`BagWriter` wraps the rosbags writer: one connection per topic, offered QoS
  profiles, one lock around every write, and a clean close (``metadata.yaml`` written)
  even when the ``with`` block is left by an exception or a signal. Against what cannot
  be caught (SIGKILL, a crash, a power cut) it closes the pending MCAP chunk and fsyncs
  the file every ``flush_interval`` (:data:`DEFAULT_FLUSH_INTERVAL`, 0.25 s), so that the
  storage file always holds complete chunks up to the last flush;
  :mod:`og_planner.bag_recovery` (``og-bag-repair``) rebuilds a finished bag from them.
* :class:`BagReader`, :func:`read_messages`, :func:`messages_by_topic` and
  :func:`bag_info` yield deserialized messages per topic (the objects of rosbags'
  typestore, built from the definitions embedded in the bag) and turn a missing, empty,
  unfinished, truncated or foreign bag into a :class:`BagError` saying which.

No rclpy import here; ``og-report`` and the tests use this module directly, the recorder
node (:mod:`og_planner.recorder_node`) feeds it raw CDR bytes from rclpy subscriptions.

Known differences from a bag of ``ros2 bag record`` (Jazzy): ``ros_distro: rosbags``; the
storage file is ``<bag>.mcap`` (not ``<bag>_0.mcap``), unsplit, with uncompressed chunks
(one per flush interval at most, instead of rosbag2's fixed-size chunks);
MCAP channels carry ``offered_qos_profiles`` but no ``topic_type_hash`` entry; a message's
``publish_time`` equals its ``log_time`` (the receive time); ``metadata.yaml`` keys are
sorted. Action types (``*_FeedbackMessage``) get a full definition that rosbags decodes
(rosbag2 on Jazzy leaves it empty; ``mcap-ros2-support`` 0.6 cannot parse its
``pkg/action/Name`` field types).
"""
from __future__ import annotations

import dataclasses
import fcntl
import os
import re
import threading
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import (Any, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple,
                    Union)

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

__all__ = [
    'BagError', 'BagInfo', 'BagMessage', 'BagReader', 'BagWriter', 'DEFAULT_FLUSH_INTERVAL',
    'InterfaceLibrary', 'INFINITE', 'PROJECT_PACKAGE', 'PROJECT_TOPICS', 'RECOVERED_KEY',
    'STORAGE_PLUGINS', 'TopicInfo',
    'bag_info', 'messages_by_topic', 'project_typestore', 'qos_profile', 'read_messages',
    'to_builtin',
]

#: The package whose interfaces every bag of this project carries.
PROJECT_PACKAGE = 'og_interfaces_msgs'

#: Every topic of the project graph (docs/ARCHITECTURE.md), relative as the nodes use them,
#: with its message type in the ``pkg/msg/Name`` form rosbag2 stores.
PROJECT_TOPICS: Mapping[str, str] = {
    'planned_trajectory': 'og_interfaces_msgs/msg/BeliefTrajectory',
    'planned_path': 'nav_msgs/msg/Path',
    'plan_markers': 'visualization_msgs/msg/MarkerArray',
    'cmd': 'og_interfaces_msgs/msg/ControlCommand',
    'range': 'og_interfaces_msgs/msg/RangeMeasurement',
    'ground_truth': 'geometry_msgs/msg/PoseStamped',
    'ground_truth_state': 'og_interfaces_msgs/msg/BeliefState',
    'robot_info': 'og_interfaces_msgs/msg/RobotInfo',
    'estimate': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'executed_belief': 'og_interfaces_msgs/msg/BeliefState',
    'execute/_action/feedback': 'og_interfaces_msgs/action/Execute_FeedbackMessage',
    'execute/_action/status': 'action_msgs/msg/GoalStatusArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    # og-demo's run settings (scenario, seeds, solver statistics) as JSON: og-report reads it.
    'run_info': 'std_msgs/msg/String',
}

#: Storage identifiers (``metadata.yaml`` ``storage_identifier``) and rosbags' plugins.
STORAGE_PLUGINS: Mapping[str, StoragePlugin] = {
    'mcap': StoragePlugin.MCAP,
    'sqlite3': StoragePlugin.SQLITE3,
}

#: How often (s) :class:`BagWriter` closes the pending MCAP chunk and flushes + fsyncs the
#: storage file, so that a killed recording loses at most this much (plus what is in flight).
DEFAULT_FLUSH_INTERVAL = 0.25

#: ``custom_data`` key (``metadata.yaml``) of a bag rebuilt from an unfinished recording by
#: :mod:`og_planner.bag_recovery`; its value says from what and how many messages.
RECOVERED_KEY = 'og_planner.recovered'

#: An infinite QoS duration the way rmw reports it and rosbag2 stores it.
INFINITE = QosTime(9223372036, 854775807)

_BASE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
_SEPARATOR = '=' * 80
_MCAP_MAGIC = b'\x89MCAP0\r\n'
_SQLITE_MAGIC = b'SQLite format 3\x00'
_TYPE_TOKEN = re.compile(r'^(\s*)([A-Za-z][A-Za-z0-9_]*(?:/[A-Za-z][A-Za-z0-9_]*){0,2})(\S*)(.*)$')
_TYPE_NAME = re.compile(r'^[a-z][a-z0-9_]*/(msg|action)/[A-Za-z][A-Za-z0-9_]*$')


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


# ---------------------------------------------------------------------------------------
# Interface definitions from the ament index
# ---------------------------------------------------------------------------------------

def _ament_prefixes() -> List[Path]:
    return [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def _source_tree_share(package: str) -> Optional[Path]:
    """``<repo>/<package>`` when this module runs from the source tree (symlink install)."""
    candidate = Path(__file__).resolve().parents[2] / package
    package_xml = candidate / 'package.xml'
    if package_xml.is_file() and f'<name>{package}</name>' in package_xml.read_text():
        return candidate
    return None


def _display_name(msgtype: str) -> str:
    """The name rosbag2 writes after ``MSG:``: ``pkg/Name`` for messages, else in full."""
    pkg, kind, name = msgtype.split('/')
    return f'{pkg}/{name}' if kind == 'msg' else msgtype


class InterfaceLibrary:
    """The interface files of installed packages and the definitions rosbag2 stores.

    Parameters
    ----------
    prefixes:
        Install prefixes to search (``<prefix>/share/<pkg>``, registered in
        ``<prefix>/share/ament_index/resource_index/packages``); default:
        ``AMENT_PREFIX_PATH``.
    share_dirs:
        Extra ``{package: directory}`` entries that take precedence (a directory holding
        ``msg/`` and ``action/``).

    Notes
    -----
    Types are named ``pkg/msg/Name`` or ``pkg/action/Name_Suffix``. The implicit types
    of an action ``A`` are derived from ``A.action`` as rosidl does: ``A_Goal``,
    ``A_Result``, ``A_Feedback`` (its three sections) and ``A_FeedbackMessage``
    (``unique_identifier_msgs/UUID goal_id`` + ``A_Feedback feedback``, the type of
    ``<action>/_action/feedback``). Relative type names inside those sections are
    qualified with the package (their context is ``pkg/msg``, not ``pkg/action``).
    Service types are not supported (rosbags' ``.msg`` parser has no ``srv`` names, and
    services are not topics).
    """

    def __init__(self, prefixes: Optional[Iterable[os.PathLike]] = None,
                 share_dirs: Optional[Mapping[str, os.PathLike]] = None) -> None:
        self._prefixes = [Path(p) for p in prefixes] if prefixes is not None else None
        self._share_dirs = {k: Path(v) for k, v in (share_dirs or {}).items()}
        self._texts: Dict[str, Tuple[str, List[str]]] = {}

    # -- locating files -----------------------------------------------------------------
    def share_dir(self, package: str) -> Path:
        """The directory holding ``package``'s ``msg/`` and ``action/`` folders.

        Raises
        ------
        BagError
            (kind ``'type'``) when the package is on no prefix.
        """
        if package in self._share_dirs:
            return self._share_dirs[package]
        prefixes = self._prefixes if self._prefixes is not None else _ament_prefixes()
        for prefix in prefixes:
            marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
            if marker.exists() and (prefix / 'share' / package).is_dir():
                self._share_dirs[package] = prefix / 'share' / package
                return self._share_dirs[package]
        source = _source_tree_share(package)
        if source is not None:
            self._share_dirs[package] = source
            return source
        raise BagError(
            f'interface package {package!r} not found on AMENT_PREFIX_PATH '
            f'({os.pathsep.join(map(str, prefixes)) or "empty"}); source the workspace',
            kind='type')

    def interfaces(self, package: str) -> List[str]:
        """Every message type of ``package``, the implicit action types included.

        Services are left out: they are never recorded as topics.
        """
        share = self.share_dir(package)
        names: List[str] = []
        for path in sorted(share.glob('msg/*.msg')):
            names.append(f'{package}/msg/{path.stem}')
        for path in sorted(share.glob('action/*.action')):
            names += [f'{package}/action/{path.stem}_{s}'
                      for s in ('Goal', 'Result', 'Feedback', 'FeedbackMessage')]
        return names

    # -- texts ----------------------------------------------------------------------------
    def text(self, msgtype: str) -> str:
        """The ``.msg`` text of one type (comments kept), as rosbag2 embeds it."""
        return self._spec(msgtype)[0]

    def dependencies(self, msgtype: str) -> List[str]:
        """The types ``msgtype``'s fields refer to directly, in order of appearance."""
        return list(self._spec(msgtype)[1])

    def definition(self, msgtype: str) -> str:
        """The full definition rosbag2 stores for a topic of type ``msgtype``.

        The type's own text, then for every (transitive) dependency, once, a line of 80
        ``=``, ``MSG: pkg/Name`` and that type's text — the ``ros2msg`` schema encoding of
        MCAP and rosbag2's ``LocalMessageDefinitionSource`` (which, like this, visits each
        type's dependencies depth first in sorted order). Action types keep their
        ``pkg/action/Name`` names, which rosbags needs to verify the RIHS01 hash
        (rosbag2 on Jazzy leaves such definitions empty).
        """
        seen: set = set()

        def expand(name: str) -> str:
            out = self.text(name)
            for dep in sorted(self.dependencies(name), key=_display_name):
                if dep not in seen:
                    seen.add(dep)
                    out += f'\n{_SEPARATOR}\nMSG: {_display_name(dep)}\n' + expand(dep)
            return out

        return expand(msgtype)

    def _spec(self, msgtype: str) -> Tuple[str, List[str]]:
        if msgtype not in self._texts:
            if not _TYPE_NAME.match(msgtype):
                raise BagError(f'message type {msgtype!r} is not of the form pkg/msg/Name',
                               kind='type')
            package, kind, name = msgtype.split('/')
            raw, qualify = self._raw_text(package, kind, name)
            self._texts[msgtype] = _parse_text(raw, package, qualify)
        return self._texts[msgtype]

    def _raw_text(self, package: str, kind: str, name: str) -> Tuple[str, bool]:
        share = self.share_dir(package)
        if kind == 'msg':
            return self._read(share / 'msg' / f'{name}.msg'), False
        base, _, suffix = name.partition('_')
        if kind == 'action':
            sections = ('Goal', 'Result', 'Feedback')
            if suffix == 'FeedbackMessage':
                return (f'unique_identifier_msgs/UUID goal_id\n'
                        f'{package}/action/{base}_Feedback feedback\n'), True
            if suffix in sections:
                parts = _sections(self._read(share / 'action' / f'{base}.action'), 3)
                return parts[sections.index(suffix)], True
        raise BagError(f'message type {package}/{kind}/{name} has no definition this library '
                       'can derive (known: msg and action Goal/Result/Feedback/'
                       'FeedbackMessage)', kind='type')

    @staticmethod
    def _read(path: Path) -> str:
        try:
            return path.read_text(encoding='utf-8')
        except OSError as err:
            raise BagError(f'no interface file {path}: {err.strerror}', kind='type',
                           path=path) from None

    # -- typestore ------------------------------------------------------------------------
    def register(self, typestore: Typestore, msgtype: str) -> None:
        """Register ``msgtype`` and its dependencies in ``typestore`` unless present.

        Raises
        ------
        BagError
            (kind ``'type'``) when a definition is missing or does not parse.
        """
        if msgtype in typestore.fielddefs:
            return
        try:
            types = get_types_from_msg(self.definition(msgtype), msgtype)
        except TypesysError as err:
            raise BagError(f'cannot parse the definition of {msgtype}: {err}',
                           kind='type') from None
        typestore.register({k: v for k, v in types.items() if k not in typestore.fielddefs})


def _sections(text: str, count: int) -> List[str]:
    parts = re.split(r'^---[ \t]*$\n?', text, flags=re.MULTILINE)
    if len(parts) != count:
        raise BagError(f'expected {count} sections separated by "---", found {len(parts)}',
                       kind='type')
    return parts


def _resolve(type_name: str, package: str) -> Optional[str]:
    """``pkg/msg/Name`` of a field type token (``None`` for built-in types)."""
    if type_name in _BASE_TYPES:
        return None
    parts = type_name.split('/')
    if len(parts) == 1:
        if type_name == 'Header':  # the ROS 1 style implicit std_msgs/Header
            return 'std_msgs/msg/Header'
        return f'{package}/msg/{type_name}'
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return type_name


def _parse_text(text: str, package: str, qualify: bool) -> Tuple[str, List[str]]:
    """Dependencies of a ``.msg`` text; with ``qualify`` relative names get the package."""
    deps: List[str] = []
    lines = []
    for line in text.splitlines():
        match = _TYPE_TOKEN.match(line)
        if match is None or not match.group(4)[:1].isspace():
            lines.append(line)
            continue
        indent, type_name, suffix, rest = match.groups()
        resolved = _resolve(type_name, package)
        if resolved is not None:
            if resolved not in deps:
                deps.append(resolved)
            if qualify and '/' not in type_name:
                line = f'{indent}{_display_name(resolved)}{suffix}{rest}'
        lines.append(line)
    out = '\n'.join(lines)
    if text.endswith('\n'):
        out += '\n'
    return out, deps


def project_typestore(library: Optional[InterfaceLibrary] = None) -> Typestore:
    """rosbags' Jazzy typestore with every type of :data:`PROJECT_PACKAGE` registered.

    Parameters
    ----------
    library:
        Where to find the interface files; default: a new :class:`InterfaceLibrary`.
    """
    library = library or InterfaceLibrary()
    store = get_typestore(Stores.ROS2_JAZZY)
    for msgtype in library.interfaces(PROJECT_PACKAGE):
        library.register(store, msgtype)
    return store


Policy = Union[str, int]


def qos_profile(reliability: Policy = 'reliable', durability: Policy = 'volatile', *,
                history: Policy = 'unknown', depth: int = 0,
                deadline_ns: Optional[int] = None, lifespan_ns: Optional[int] = None,
                liveliness: Policy = 'automatic',
                liveliness_lease_duration_ns: Optional[int] = None,
                avoid_ros_namespace_conventions: bool = False) -> Qos:
    """An offered QoS profile as rosbag2 stores it (``metadata.yaml``, MCAP channel).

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


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------

class BagWriter:
    """Write a rosbag2 bag (version 9, MCAP or sqlite3) from raw CDR messages.

    Parameters
    ----------
    path:
        Bag directory to create; it must not exist (never overwritten).
    storage:
        ``'mcap'`` (default, Jazzy's default) or ``'sqlite3'``.
    typestore:
        Types to write; default :func:`project_typestore`. Types missing from it are
        looked up on the ament index by :meth:`add_topic`.
    library:
        Interface files (definitions embedded in the bag); default: a new
        :class:`InterfaceLibrary`.
    flush_interval:
        MCAP only: every ``flush_interval`` s (default :data:`DEFAULT_FLUSH_INTERVAL`) a
        background thread calls :meth:`flush`, whether messages arrive or not. ``None``:
        no timer (chunks of rosbags' 1 MiB; :meth:`flush` can still be called).

    Raises
    ------
    BagError
        ``kind='exists'`` if ``path`` exists, ``kind='usage'`` for an unknown storage or
        a ``flush_interval`` that is not a positive number.

    Notes
    -----
    Use as a context manager, or call :meth:`open` and :meth:`close`. Leaving the
    ``with`` block by any exception (``KeyboardInterrupt`` included) still closes the bag
    cleanly — what was written is kept and ``metadata.yaml`` is written. All methods are
    thread-safe (one lock). Bad calls (unknown type or topic, wrong argument types) raise
    :class:`BagError` before anything is written.

    Surviving a kill (MCAP): rosbags' MCAP writer keeps the pending chunk (the schemas,
    channels and messages since the last chunk) in memory until it reaches 1 MiB, and the
    file object buffers on top of that, so a SIGKILL used to leave an empty or unreadable
    file. Here :meth:`open` writes the MCAP header through to the file, and
    :meth:`flush` — on the timer — closes the pending chunk when it holds a message (the
    chunk and its message indexes are written by rosbags' own ``close_chunk``), flushes
    the file object and fsyncs the file. After a kill the storage file is then a
    valid MCAP data section — header, complete chunks, possibly one cut-off record at
    the end — without summary, footer or ``metadata.yaml``;
    :func:`og_planner.bag_recovery.recover_bag` (``og-bag-repair``, run by ``og-report``
    on its own) rebuilds a finished bag from it. A clean :meth:`close` writes the same
    rosbag2 bag as before, only with more, smaller chunks. While the bag is open the
    storage file carries an exclusive ``flock`` (released by the kernel when the process
    dies, best effort: skipped where the file system has no ``flock``), so that recovery
    can refuse a bag that is still being recorded.
    """

    def __init__(self, path: os.PathLike, storage: str = 'mcap', *,
                 typestore: Optional[Typestore] = None,
                 library: Optional[InterfaceLibrary] = None,
                 flush_interval: Optional[float] = DEFAULT_FLUSH_INTERVAL) -> None:
        self.path = Path(path)
        if storage not in STORAGE_PLUGINS:
            raise BagError(f'storage must be one of {sorted(STORAGE_PLUGINS)}, got {storage!r}')
        if flush_interval is not None and (
                isinstance(flush_interval, bool) or not isinstance(flush_interval, (int, float))
                or not 0.0 < float(flush_interval) < float('inf')):
            raise BagError(f'flush_interval must be a positive number of seconds or None, '
                           f'got {flush_interval!r}')
        self.flush_interval = None if flush_interval is None else float(flush_interval)
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{self.path} exists already; refusing to overwrite it '
                           '(choose a new bag directory)', kind='exists', path=self.path)
        self.storage = storage
        self.library = library or InterfaceLibrary()
        self.typestore = typestore if typestore is not None else project_typestore(self.library)
        self._writer: Optional[Writer] = None
        self._connections: Dict[str, Connection] = {}
        self._counts: Dict[str, int] = {}
        self._closed = False
        self._lock = threading.Lock()
        self._sync_lock = threading.Lock()  # fsync outside _lock; close() waits for it
        self._stop_flushing = threading.Event()
        self._flusher: Optional[threading.Thread] = None
        #: Chunks closed by :meth:`flush`, and the last error of the flush thread.
        self.flushes = 0
        self.flush_error: Optional[BaseException] = None

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> 'BagWriter':
        """Create the bag directory and its storage file."""
        with self._lock:
            if self._writer is not None or self._closed:
                raise BagError(f'bag {self.path} was opened already')
            writer = Writer(self.path, version=9, storage_plugin=STORAGE_PLUGINS[self.storage])
            try:
                writer.open()
            except WriterError as err:
                raise BagError(str(err), kind='exists', path=self.path) from None
            except OSError as err:  # e.g. no permission: leave nothing half-made behind
                if self.path.is_dir() and not any(self.path.iterdir()):
                    self.path.rmdir()
                raise BagError(f'cannot create bag {self.path}: {err}', path=self.path) from None
            self._writer = writer
            handle = self._mcap_file()
            if handle is not None:
                try:
                    fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:  # a file system without flock: recovery cannot tell then
                    pass
                handle.flush()  # the magic and header record: never a 0-byte file
                os.fsync(handle.fileno())
        if self._mcap_file() is not None and self.flush_interval is not None:
            self._flusher = threading.Thread(target=self._flush_loop, daemon=True,
                                             name=f'flush {self.path.name}')
            self._flusher.start()
        return self

    def _mcap_file(self) -> Any:
        """The open file object of rosbags' MCAP storage writer (``None`` for sqlite3)."""
        storage = getattr(self._writer, 'storage', None)
        handle = getattr(storage, 'bio', None)
        if handle is None or not hasattr(storage, 'close_chunk') \
                or not hasattr(storage, 'chunk'):
            return None
        return handle

    def _flush_loop(self) -> None:
        assert self.flush_interval is not None
        while not self._stop_flushing.wait(self.flush_interval):
            try:
                self.flush()
            except (OSError, ValueError) as err:  # e.g. disk full: keep recording
                self.flush_error = err

    def flush(self) -> bool:
        """Write what was recorded so far through to the disk (MCAP; no-op for sqlite3).

        Closes the pending chunk if it holds a message, flushes the file object and
        fsyncs the storage file. Called every :attr:`flush_interval` s by the
        writer's own thread.

        Returns
        -------
        bool
            True when a chunk was closed.
        """
        with self._lock:
            handle = self._mcap_file()
            if handle is None:
                return False
            storage = self._writer.storage  # type: ignore[union-attr]
            closed = bool(storage.chunk.msgs)
            if closed:
                storage.close_chunk()
                self.flushes += 1
            handle.flush()
            fileno = handle.fileno()
        with self._sync_lock:  # messages keep being written meanwhile
            if self._writer is not None:
                os.fsync(fileno)
        return closed

    def set_custom_data(self, key: str, value: str) -> None:
        """Set an entry of ``metadata.yaml``'s ``custom_data`` (written on close)."""
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise BagError(f'custom_data: key and value must be strings, got {key!r}: '
                           f'{value!r}')
        with self._lock:
            if self._writer is None:
                raise BagError(f'bag {self.path} is not open')
            self._writer.set_custom_data(key, value)

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._writer is not None

    def close(self) -> Dict[str, int]:
        """Finish the storage file and write ``metadata.yaml`` (idempotent).

        Returns
        -------
        dict
            Messages written per topic.
        """
        self._stop_flushing.set()
        flusher, self._flusher = self._flusher, None
        if flusher is not None and flusher is not threading.current_thread():
            flusher.join()
        with self._sync_lock, self._lock:
            writer, self._writer = self._writer, None
            self._closed = True
            if writer is not None:
                try:
                    writer.close()
                except BaseException:
                    writer.abort()
                    raise
            return dict(self._counts)

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- content ---------------------------------------------------------------------------
    @property
    def counts(self) -> Dict[str, int]:
        """Messages written so far per topic (topics without messages included)."""
        with self._lock:
            return dict(self._counts)

    @property
    def topics(self) -> Dict[str, str]:
        """``{topic: message type}`` of the connections added so far."""
        with self._lock:
            return {t: c.msgtype for t, c in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = (),
                  definition: Optional[str] = None) -> None:
        """Add a topic (a connection); adding the same topic and type again is a no-op.

        Parameters
        ----------
        topic:
            Fully qualified topic name (``/range``, ``/ns/execute/_action/feedback``).
        msgtype:
            ``pkg/msg/Name`` (or an implicit action type such as
            ``og_interfaces_msgs/action/Execute_FeedbackMessage``).
        offered_qos:
            QoS profiles offered by the topic's publishers (see :func:`qos_profile`).
        definition:
            The full definition to embed (``ros2msg``, as in another bag); default: from
            the :class:`InterfaceLibrary`. The type must be in the typestore then (the
            RIHS01 hash is computed from it).

        Raises
        ------
        BagError
            When the bag is not open, the name is not absolute, the topic was added with
            another type, or the type's definition cannot be found (``kind='type'``).
        """
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise BagError(f'topic must be a fully qualified name (/...), got {topic!r}')
        if not isinstance(msgtype, str) or not _TYPE_NAME.match(msgtype):
            raise BagError(f'{topic}: message type must be pkg/msg/Name, got {msgtype!r}',
                           kind='type')
        qos = list(offered_qos)
        if not all(isinstance(q, Qos) for q in qos):
            raise BagError(f'{topic}: offered_qos must be rosbags Qos profiles (qos_profile())')
        with self._lock:
            if self._writer is None:
                raise BagError(f'bag {self.path} is not open')
            known = self._connections.get(topic)
            if known is not None:
                if known.msgtype != msgtype:
                    raise BagError(f'{topic} is recorded as {known.msgtype}; cannot add it '
                                   f'again as {msgtype}')
                return
            if msgtype not in self.typestore.fielddefs:
                if definition is not None:
                    raise BagError(f'{topic}: {msgtype} is not in the typestore', kind='type')
                self.library.register(self.typestore, msgtype)
            if definition is None:
                definition = self._definition(topic, msgtype)
            connection = self._writer.add_connection(
                topic, msgtype, msgdef=definition, rihs01=self.typestore.hash_rihs01(msgtype),
                serialization_format='cdr', offered_qos_profiles=qos)
            self._connections[topic] = connection
            self._counts[topic] = 0

    def _definition(self, topic: str, msgtype: str) -> str:
        try:
            return self.library.definition(msgtype)
        except BagError:  # in the typestore only: rosbags regenerates the text
            try:
                return self.typestore.generate_msgdef(msgtype, ros_version=2)[0]
            except (TypesysError, AssertionError, KeyError) as err:
                raise BagError(f'{topic}: no definition of {msgtype} to embed: {err}',
                               kind='type') from None

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one CDR-serialized message of an added topic.

        Parameters
        ----------
        topic:
            A topic given to :meth:`add_topic`.
        timestamp_ns:
            Receive time [ns since the epoch] (rosbag2's message timestamp).
        data:
            The CDR bytes (as from an rclpy ``raw=True`` subscription or
            ``rclpy.serialization.serialize_message``).

        Raises
        ------
        BagError
            For a closed bag, an unknown topic, a negative or non-integer time or data that
            is not bytes-like — nothing is written then.
        """
        if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, (int, np.integer)) \
                or timestamp_ns < 0:
            raise BagError(f'{topic}: timestamp must be a non-negative int [ns], '
                           f'got {timestamp_ns!r}')
        if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) < 4:
            raise BagError(f'{topic}: data must be CDR bytes (>= 4 bytes), got '
                           f'{type(data).__name__}')
        with self._lock:
            if self._writer is None:
                raise BagError(f'bag {self.path} is not open (closed: {self._closed})')
            connection = self._connections.get(topic)
            if connection is None:
                raise BagError(f'{topic} was not added to bag {self.path} (add_topic first)')
            self._writer.write(connection, int(timestamp_ns), bytes(data))
            self._counts[topic] += 1


# ---------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------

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

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message [ns] (0 for an empty bag)."""
        return max(0, self.end_ns - self.start_ns) if self.message_count else 0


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


def _storage_files(path: Path) -> List[Path]:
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


def _check_bag(path: Path) -> None:
    """Raise :class:`BagError` for what is plainly not a readable bag at ``path``."""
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
    storages = _storage_files(path)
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
        _check_bag(self.path)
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
        return self.open()

    def __exit__(self, *exc: object) -> None:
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
        """Decoded :class:`BagMessage` objects in time order (optionally of some topics)."""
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
